"""Explaining drift: the reference's clock offset and body frame, and calibration models of the gyro.

Each estimate is derived in ``docs/kinematics.md`` §6:

* :func:`coarse_time_offset` cross-correlates |ω| of the gyro with the rate
  magnitude the reference's orientation implies, over ±``max_offset_ns``;
* :func:`rate_frame_rotation` is the constant rotation R_bs with
  ω_ref,b = R_bs·(ω_s − b), a weighted Kabsch fit over rate pairs;
* :func:`fit_model` is the joint Gauss–Newton fit of a calibration model
  (bias, piecewise-linear bias, per-axis scale or a full 3 × 3 matrix) with,
  where asked, the time offset and the frame rotation, to the orientation
  error; its standard errors come from the fit's Jacobian;
* :func:`score_models` fits each model on the first 70 % of the overlap and
  scores it on the last 30 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.errors import ConfigError, ReferenceDataError
from imuprop.model import (
    CalibrationInfo,
    FitParameter,
    FrameRotationInfo,
    GyroStream,
    ModelScore,
    OrientationSeries,
    TimeOffsetInfo,
)
from imuprop.options import FitModel, RunSpec
from imuprop.progress import Progress
from imuprop.quality import take
from imuprop.reference import REFERENCE_GAP_FACTOR, associate, reference_gap_ns
from imuprop.segments import integrate_segments

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_MOTION_RAD_S = 0.05
"""Below this RMS rate magnitude (about 3°/s) the reference's motion cannot pin a clock offset."""
MIN_CORRELATION = 0.3
"""A correlation peak below this says nothing about the offset."""
MAX_JACOBIAN_ENTRIES = 20_000_000
"""Residuals × parameters of one fit at most (160 MB of float64)."""
MAX_FIT_ROWS = 20_000
"""Samples the error is measured at in one fit at most (evenly spread over the overlap)."""
TRAIN_FRACTION = 0.7
"""Share of the overlap (in time) the out-of-sample fits see."""
_FIT_MARGIN_NS = 50_000_000  # rows this close to the reference's ends stay covered while the offset moves


# --- the reference's own rates ---------------------------------------------------------


def reference_rates(ref: OrientationSeries, offset_ns: int = 0) -> tuple[IntArray, FloatArray, FloatArray]:
    """Body rates between consecutive reference rows: (t_mid_ns ``(M,)``, ω_b ``(M, 3)`` rad/s, dt ``(M,)`` s).

    The stamps are shifted by ``offset_ns``; intervals longer than
    ``REFERENCE_GAP_FACTOR`` × the median spacing (holes) are left out.
    """
    if len(ref) < 2:
        return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)
    steps = np.diff(ref.t_ns)
    keep = steps <= REFERENCE_GAP_FACTOR * float(np.median(steps))
    q0, q1 = ref.quat_wxyz[:-1][keep], ref.quat_wxyz[1:][keep]
    dt = steps[keep].astype(np.float64) * 1e-9
    rot = so3.rotvec_between(q0, q1)
    t_mid = ref.t_ns[:-1][keep] + steps[keep] // 2 + np.int64(offset_ns)
    return t_mid, rot / dt[:, None], dt


def _box_mean(t_ns: IntArray, x: FloatArray, width_ns: int) -> FloatArray:
    """Mean of ``x`` ``(N,)`` over ±``width_ns``/2 around each sample."""
    lo = np.searchsorted(t_ns, t_ns - width_ns // 2, side="left")
    hi = np.searchsorted(t_ns, t_ns + width_ns // 2, side="right")
    csum = np.concatenate([[0.0], np.cumsum(x)])
    out: FloatArray = (csum[hi] - csum[lo]) / (hi - lo)
    return out


def _correlation(a: FloatArray, b: FloatArray) -> float:
    a, b = a - a.mean(), b - b.mean()
    den = math.sqrt(float(a @ a) * float(b @ b))
    return float(a @ b) / den if den > 0 else 0.0


def coarse_time_offset(
    work: GyroStream, ref: OrientationSeries, *, max_offset_ns: int, base_offset_ns: int = 0
) -> TimeOffsetInfo:
    """The offset maximising the correlation of |ω_gyro| and |ω_ref| (``docs/kinematics.md`` §6.1).

    Lags are tried at every gyro interval within ±``max_offset_ns`` of
    ``base_offset_ns``, and the peak is refined by a parabola through its
    neighbours. The gyro's |ω| is first averaged over the reference's spacing,
    so both signals see the same bandwidth.

    Returns:
        ``TimeOffsetInfo`` with ``refined=False``; ``note`` says why when the
        motion or the correlation is too weak to tell.
    """
    t_mid, rate, _ = reference_rates(ref, base_offset_ns)
    if t_mid.size < 4 or len(work) < 4:
        raise ReferenceDataError(f"{ref.source}: time_offset='auto': expected 4 or more reference intervals")
    dt_ns = max(int(np.median(np.diff(work.t_ns))), 1)
    spacing = int(np.median(np.diff(ref.t_ns)))
    gyro = _box_mean(work.t_ns, np.linalg.norm(work.omega_b, axis=1), max(spacing, dt_ns))
    mag = np.linalg.norm(rate, axis=1)
    t_g = (work.t_ns - work.t_ns[0]).astype(np.float64)
    t_r = (t_mid - work.t_ns[0]).astype(np.float64)
    n_lag = max_offset_ns // dt_ns
    # Past these lags the two spans do not overlap at all: a bound far past them costs nothing.
    first = max(-n_lag, math.floor((t_g[0] - t_r[-1]) / dt_ns) - 1)
    last = min(n_lag, math.ceil((t_g[-1] - t_r[0]) / dt_ns) + 1)
    lags = np.arange(first, last + 1) * dt_ns
    corr = np.full(lags.size, -np.inf)
    # A lag counts when it keeps at least half the overlap there is without one.
    enough = max(8, int(np.count_nonzero((t_g >= t_r[0]) & (t_g <= t_r[-1]))) // 2)
    for i, lag in enumerate(lags):
        inside = (t_g >= t_r[0] + lag) & (t_g <= t_r[-1] + lag)
        if np.count_nonzero(inside) >= enough:
            corr[i] = _correlation(gyro[inside], np.interp(t_g[inside], t_r + lag, mag))
    if not np.any(np.isfinite(corr)):
        raise ReferenceDataError(
            f"{ref.source}: time_offset='auto': the reference overlaps the gyro log too little to correlate"
        )
    k = int(np.argmax(corr))
    shift = 0.0
    if 0 < k < lags.size - 1 and np.all(np.isfinite(corr[k - 1 : k + 2])):
        c0, c1, c2 = corr[k - 1], corr[k], corr[k + 1]
        den = c0 - 2.0 * c1 + c2
        shift = 0.5 * (c0 - c2) / den if den < 0 else 0.0
    offset = base_offset_ns + round(float(lags[k]) + shift * dt_ns)
    motion = float(np.sqrt(np.mean(mag * mag)))
    note = None
    if motion < MIN_MOTION_RAD_S:
        note = f"too little rotation to tell the offset (RMS rate {motion:.3g} rad/s)"
    elif corr[k] < MIN_CORRELATION:
        note = f"the rate magnitudes hardly correlate (peak {corr[k]:.2f})"
    elif abs(int(lags[k])) == n_lag * dt_ns:
        note = f"the correlation peaks at the edge of ±{max_offset_ns * 1e-9:g} s; widen max_time_offset"
    return TimeOffsetInfo(
        mode="auto",
        coarse_ns=offset,
        correlation=float(corr[k]),
        motion_rad_s=motion,
        max_ns=int(max_offset_ns),
        refined=False,
        note=note,
    )


def _rate_pairs(work: GyroStream, ref: OrientationSeries, offset_ns: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per reference interval inside the gyro span: (gyro mean rate ``(M, 3)``, reference body rate, dt s)."""
    t_mid, rate, dt = reference_rates(ref, offset_ns)
    half = np.rint(0.5e9 * dt).astype(np.int64)
    a, b = t_mid - half, t_mid + half
    inside = (a >= work.t_ns[0]) & (b <= work.t_ns[-1])
    t = (work.t_ns - work.t_ns[0]).astype(np.float64) * 1e-9
    h = np.diff(t)
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (work.omega_b[1:] + work.omega_b[:-1]) * h[:, None], 0)])
    ta = (a[inside] - work.t_ns[0]).astype(np.float64) * 1e-9
    tb = (b[inside] - work.t_ns[0]).astype(np.float64) * 1e-9
    gyro = np.stack([(np.interp(tb, t, cum[:, i]) - np.interp(ta, t, cum[:, i])) for i in range(3)], axis=1)
    return gyro / np.maximum(tb - ta, 1e-12)[:, None], rate[inside], dt[inside]


def rate_frame_rotation(work: GyroStream, ref: OrientationSeries, offset_ns: int) -> tuple[FloatArray, FloatArray, int]:
    """R_bs from rate pairs: ω_ref,b = R_bs·(ω_s − b) by a weighted Kabsch fit (``docs/kinematics.md`` §6.2).

    Each reference interval gives the body rate it implies and the gyro's mean
    rate over the same interval (from the running integral of ω). Centring
    both sets removes the unknown bias; the SVD of their cross-covariance gives
    the rotation.

    Returns:
        (q_bs ``(4,)`` wxyz, the bias this implies ``(3,)`` rad/s, pairs used).
    """
    x, y, w = _rate_pairs(work, ref, offset_ns)
    if w.size < 3:
        raise ReferenceDataError(f"{ref.source}: frame_rotation='auto': expected 3 or more reference intervals")
    xm, ym = (w @ x) / w.sum(), (w @ y) / w.sum()
    cross = ((x - xm) * w[:, None]).T @ (y - ym)
    u, _, vt = np.linalg.svd(cross)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r_bs = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    bias = xm - r_bs.T @ ym
    return so3.matrix_to_quat(r_bs), bias, int(w.size)


def rotate_reference(ref: OrientationSeries, q_bs: FloatArray) -> OrientationSeries:
    """The reference in the IMU frame: q_is = q_ib ⊗ q_bs at every row."""
    return replace(ref, quat_wxyz=so3.quat_normalize(so3.quat_multiply(ref.quat_wxyz, q_bs)))


def frame_info(
    mode: str,
    q_bs: FloatArray,
    *,
    rate_fit_rpy_deg: tuple[float, float, float] | None = None,
    rate_pairs: int | None = None,
    standard_error_deg: tuple[float, float, float] | None = None,
) -> FrameRotationInfo:
    """The report's ``frame_rotation`` block of q_bs (degrees ZYX and the quaternion)."""
    q = so3.quat_canonical(so3.quat_normalize(q_bs))
    rpy = np.degrees(so3.quat_to_euler_zyx(q))
    return FrameRotationInfo(
        mode=mode,
        rpy_deg=(float(rpy[0]), float(rpy[1]), float(rpy[2])),
        quat_wxyz=(float(q[0]), float(q[1]), float(q[2]), float(q[3])),
        rate_fit_rpy_deg=rate_fit_rpy_deg,
        rate_pairs=rate_pairs,
        standard_error_deg=standard_error_deg,
    )


# --- calibration models: the joint fit --------------------------------------------------


@dataclass(frozen=True)
class ModelSpec:
    """A calibration model: ω = M⁻¹·(ω_m − b(t)).

    Attributes:
        fit: ``bias`` (M = I), ``bias+scale`` (M diagonal) or ``full`` (M any 3 × 3).
        drift_s: knot spacing of a piecewise-linear b(t), s; ``None`` is a constant b.
        fixed_bias: when not ``None``, b is held at this ``(3,)`` rad/s and not fitted.
    """

    fit: FitModel = FitModel.BIAS
    drift_s: float | None = None
    fixed_bias: tuple[float, float, float] | None = None

    @property
    def label(self) -> str:
        """``bias``, ``bias+scale``, ``full``, with ``, drift N s`` for a piecewise-linear bias."""
        return self.fit.value + ("" if self.drift_s is None else f", drift {self.drift_s:g} s")


@dataclass(frozen=True)
class Calibration:
    """A fitted model, applicable to any stream on the gyro's clock.

    Attributes:
        model: what was fitted.
        knots_ns: ``(K,)`` knot times of b(t) (one knot: a constant bias).
        bias_knots: ``(K, 3)`` b at the knots, rad/s; linear between them and beyond the ends.
        matrix: ``(3, 3)`` M.
        offset_ns: the reference's time offset.
        q_bs: ``(4,)`` the reference's body frame relative to the IMU frame.
    """

    model: ModelSpec
    knots_ns: IntArray
    bias_knots: FloatArray
    matrix: FloatArray
    offset_ns: int
    q_bs: FloatArray

    def bias_at(self, t_ns: IntArray) -> FloatArray:
        """b(t) ``(N, 3)`` rad/s."""
        return _knot_values(t_ns, self.knots_ns, self.bias_knots)

    def correct(self, stream: GyroStream) -> FloatArray:
        """The calibrated rates M⁻¹·(ω_m − b(t)) ``(N, 3)`` of ``stream``."""
        out: FloatArray = (stream.omega_b - self.bias_at(stream.t_ns)) @ np.linalg.inv(self.matrix).T
        return out

    @property
    def is_constant_bias(self) -> bool:
        """True when the model is a constant bias with M = I (plain bias subtraction)."""
        return self.knots_ns.size == 1 and bool(np.array_equal(self.matrix, np.eye(3)))


@dataclass(frozen=True)
class FitProblem:
    """What one fit integrates and compares.

    Attributes:
        stream: the gyro samples integrated (starting where the reference covers
            them with a margin for the offset to move).
        parts: segments of ``stream`` integrated on their own.
        reference: the reference as read (its own frame and clock).
        offset_ns: the time offset the fit starts from.
        q_bs: ``(4,)`` the frame rotation it starts from.
        rows: ``(m,)`` indices of ``stream`` where the error is measured.
        spec: the run integrated.
        q0_wxyz: the fixed start orientation, or ``None`` to start from the reference.
        kept: what every fit of this problem computes alike, once the first has: the
            reference at ``stream``'s stamps at the start offset and rotation
            (:func:`_associated`) and the start bias (:func:`_bias_start`). It does not
            depend on ``rows`` (:meth:`measured_at` shares it); a problem made by
            :func:`dataclasses.replace` starts without it.
    """

    stream: GyroStream
    parts: Sequence[slice]
    reference: OrientationSeries
    offset_ns: int
    q_bs: FloatArray
    rows: IntArray
    spec: RunSpec
    q0_wxyz: FloatArray | None = None
    kept: dict[str, FloatArray] = field(default_factory=dict, init=False, compare=False, repr=False)

    def measured_at(self, rows: IntArray) -> FitProblem:
        """This problem with the error measured at ``rows`` instead, sharing :attr:`kept`."""
        out = replace(self, rows=rows)
        object.__setattr__(out, "kept", self.kept)  # frozen: the one field set after the copy
        return out


def _knot_index(t_ns: IntArray, knots_ns: IntArray) -> tuple[IntArray, FloatArray]:
    """The knot interval of each time and the fraction into it (below 0 or above 1 beyond the ends)."""
    t = (t_ns - knots_ns[0]).astype(np.float64)
    k = (knots_ns - knots_ns[0]).astype(np.float64)
    idx = np.clip(np.searchsorted(k, t, side="right") - 1, 0, k.size - 2)
    return idx, (t - k[idx]) / (k[idx + 1] - k[idx])


def _knot_values(t_ns: IntArray, knots_ns: IntArray, values: FloatArray) -> FloatArray:
    """``(N, 3)`` the piecewise-linear function through ``values`` ``(K, 3)`` at the knots, linear beyond the ends."""
    if knots_ns.size == 1:
        return np.broadcast_to(values[0], (t_ns.size, 3)).copy()
    idx, u = _knot_index(t_ns, knots_ns)
    out: FloatArray = (1.0 - u)[:, None] * values[idx] + u[:, None] * values[idx + 1]
    return out


def _knots(t0_ns: int, t1_ns: int, drift_s: float | None, max_count: int | None = None) -> IntArray:
    """The bias knots over [t0, t1], ``drift_s`` s apart (whole ns), or the one knot of a constant bias.

    Raises:
        ConfigError: more than ``max_count`` knots, or a spacing below a nanosecond.
    """
    if drift_s is None:
        return np.array([t0_ns], dtype=np.int64)
    step = round(drift_s * 1e9)
    if step < 1:
        raise ConfigError(f"bias_drift_s {drift_s:g}: expected knots a nanosecond apart or more", param="bias_drift_s")
    count = max(2, math.ceil((t1_ns - t0_ns) / step) + 1)
    if max_count is not None and count > max_count:  # counted before a knot is made
        raise ConfigError(
            f"bias_drift_s {drift_s:g}: {count} knots over {(t1_ns - t0_ns) * 1e-9:.6g} s is beyond "
            f"{MAX_JACOBIAN_ENTRIES:.0e} Jacobian entries; expected knots further apart",
            param="bias_drift_s",
        )
    return np.int64(t0_ns) + step * np.arange(count, dtype=np.int64)


@dataclass(frozen=True)
class _Layout:
    """Where each parameter sits in θ: bias knots, matrix entries, offset (s), rotation (rad)."""

    knots_ns: IntArray
    model: ModelSpec
    offset: bool
    rotation: bool

    @property
    def n_bias(self) -> int:
        return 0 if self.model.fixed_bias is not None else 3 * self.knots_ns.size

    @property
    def entries(self) -> list[tuple[int, int]]:
        """M's fitted entries (row, column): none, the diagonal, or all of them.

        With the frame rotation fitted too, ``full`` fits M's upper triangle: a
        rotation of M is the frame rotation itself (M = Q·U), so the two
        together would not be determined.
        """
        if self.model.fit is FitModel.BIAS:
            return []
        if self.model.fit is FitModel.BIAS_SCALE:
            return [(0, 0), (1, 1), (2, 2)]
        return [(r, c) for r in range(3) for c in range(3) if c >= r or not self.rotation]

    @property
    def n_matrix(self) -> int:
        return len(self.entries)

    def matrix_theta(self, matrix: FloatArray) -> FloatArray:
        """The fitted entries of M as they sit in θ."""
        return np.array([matrix[r, c] for r, c in self.entries], dtype=np.float64)

    @property
    def size(self) -> int:
        return self.n_bias + self.n_matrix + int(self.offset) + 3 * int(self.rotation)

    def unpack(self, theta: FloatArray, problem: FitProblem) -> tuple[FloatArray, FloatArray, int, FloatArray]:
        """(bias knots ``(K, 3)``, M, offset ns, q_bs) of θ."""
        i = self.n_bias
        fixed = self.model.fixed_bias
        knots = theta[:i].reshape(-1, 3) if fixed is None else np.array([fixed], dtype=np.float64)
        matrix = np.eye(3) if self.n_matrix == 0 else np.zeros((3, 3))
        for (r, c), v in zip(self.entries, theta[i : i + self.n_matrix], strict=True):
            matrix[r, c] = v
        i += self.n_matrix
        offset = problem.offset_ns + (round(float(theta[i]) * 1e9) if self.offset else 0)
        i += int(self.offset)
        q_bs = problem.q_bs if not self.rotation else so3.quat_multiply(problem.q_bs, so3.quat_exp(theta[i : i + 3]))
        return knots, matrix, offset, q_bs

    def start(self, bias0: FloatArray) -> FloatArray:
        parts = [np.tile(bias0, self.knots_ns.size) if self.model.fixed_bias is None else np.zeros(0)]
        parts.append(self.matrix_theta(np.eye(3)))
        parts.append(np.zeros(int(self.offset) + 3 * int(self.rotation)))
        return np.concatenate(parts)

    def names(self) -> list[tuple[str, str]]:
        out = [(f"bias_{a}@{k}", "rad/s") for k in range(self.n_bias // 3) for a in "xyz"]
        if self.model.fit is FitModel.BIAS_SCALE:
            out += [(f"scale_{a}", "1") for a in "xyz"]
        else:
            out += [(f"M_{'xyz'[r]}{'xyz'[c]}", "1") for r, c in self.entries]
        out += [("time_offset", "s")] if self.offset else []
        return out + ([(f"frame_rotation_{a}", "rad") for a in "xyz"] if self.rotation else [])


@dataclass(frozen=True)
class _Eval:
    """One evaluation of the fit at θ."""

    residual: FloatArray  # (m, 3) rad
    quat_wxyz: FloatArray  # (N, 4) the integrated run
    omega: FloatArray  # (N, 3) calibrated rates
    matrix: FloatArray


def _evaluate(theta: FloatArray, layout: _Layout, problem: FitProblem) -> _Eval:
    knots, matrix, offset, q_bs = layout.unpack(theta, problem)
    stream = problem.stream
    ref = _associated(problem, offset, q_bs)
    q0 = problem.q0_wxyz if problem.q0_wxyz is not None else so3.quat_normalize(ref[0])
    centred = stream.omega_b - (knots[0] if knots.shape[0] == 1 else _knot_values(stream.t_ns, layout.knots_ns, knots))
    minv = np.linalg.inv(matrix)
    diagonal = not np.any(minv - np.diag(np.diag(minv)))  # bias, bias+scale: x·d + y·0 + z·0 is x·d, so no product
    omega = centred * np.diag(minv) if diagonal else centred @ minv.T
    if not np.all(np.isfinite(q0)):  # an offset that moves a gap of the reference onto the start: as far off as can be
        return _Eval(np.full((problem.rows.size, 3), math.pi), np.full((len(stream), 4), np.nan), omega, matrix)
    traj = integrate_segments(stream.replace(omega_b=omega), problem.parts, q0, ref, spec=problem.spec)
    rows = problem.rows
    r = so3.rotvec_between(ref[rows], traj.quat_wxyz[rows])
    return _Eval(np.nan_to_num(r, nan=math.pi), traj.quat_wxyz, omega, matrix)


def _associated(problem: FitProblem, offset_ns: int, q_bs: FloatArray) -> FloatArray:
    """``(N, 4)`` the reference at the stream's stamps, shifted by ``offset_ns`` and rotated by ``q_bs``.

    The problem's own offset and rotation, where a fit that fits neither
    evaluates it every time, is slerped once and kept (read-only).
    """
    start = offset_ns == problem.offset_ns and bool(np.array_equal(q_bs, problem.q_bs))
    if start and "reference" in problem.kept:
        return problem.kept["reference"]
    series = problem.reference if not np.any(q_bs[1:]) else rotate_reference(problem.reference, q_bs)
    ref = associate(series, problem.stream.t_ns, offset_ns, reference_gap_ns(problem.reference))
    if start:
        ref.flags.writeable = False
        problem.kept["reference"] = ref
    return ref


def _rate_jacobian(ev: _Eval, layout: _Layout, problem: FitProblem) -> FloatArray:
    """∂r/∂(bias, M) ``(3m, P_ω)`` from the first-order propagation of rate errors (``docs/kinematics.md`` §6.3).

    A rate error δω_j over interval j turns the orientation at every later
    measured sample k by R_kᵀ·R_j·δω_j·h_j (body frame at k); summed per
    segment, since each segment restarts from the reference. The sums of
    h_j·R_j over the intervals before each measured sample (per bias knot, and
    times ω_j for M) are taken through the quaternion's quadratic terms, of
    which R_j is linear (:func:`_rotation_sums`): ten running sums over the
    intervals instead of a matrix for each.
    """
    stream, rows = problem.stream, problem.rows
    n_b, n_m, k = layout.n_bias, layout.n_matrix, layout.knots_ns.size
    unit = so3.quat_normalize(ev.quat_wxyz)
    h = np.diff(stream.t_ns).astype(np.float64) * 1e-9
    minv = np.linalg.inv(ev.matrix)
    jac = np.zeros((rows.size, 3, n_b + n_m))
    idx, u = _knot_index(stream.t_ns[:-1], layout.knots_ns) if k > 1 else (None, None)
    entries = np.array(layout.entries, dtype=np.int64).reshape(-1, 2)  # M's fitted (row, column)
    for part in problem.parts:
        a, b = int(part.start or 0), int(part.stop or len(stream))
        mine = np.flatnonzero((rows >= a) & (rows < b))
        if mine.size == 0 or b - a < 2:
            continue
        ends = rows[mine]  # the intervals a .. end − 1 come before each measured sample
        quad, w, upto = _quadratic_terms(unit[a : b - 1]), h[a : b - 1], ends - a
        r_k = so3.quat_to_matrix(unit[ends])
        if n_b:
            if idx is None or u is None:
                sums = _rotation_sums(quad, w, upto)[:, None]  # (Q, 1, 3, 3)
            else:
                # Interval j's error moves knots idx_j and idx_j + 1 by (1 − u_j) and u_j; the intervals
                # of one knot interval are consecutive, so each knot's sum is one range of a running sum.
                first = np.searchsorted(idx[a : b - 1], np.arange(k), side="left")
                last = np.append(first[1:], w.size)
                sums = _rotation_sums(quad, w * (1.0 - u[a : b - 1]), upto, (first, last))
                sums[:, 1:] += _rotation_sums(quad, w * u[a : b - 1], upto, (first[:-1], last[:-1]))
            cum = -(sums @ minv)  # Σ −h_j·R_j·M⁻¹: the rate error's effect before it is rotated to sample k
            jac[mine, :, :n_b] = np.einsum("qab,qiac->qbic", r_k, cum, optimize=True).reshape(mine.size, 3, n_b)
        if n_m:
            omega = ev.omega[a : b - 1]
            # Σ h_j·R_j[a, β]·ω_j[c], then the entry (r, c) of M moves by −Σ_β …[a, β, c]·M⁻¹[β, r].
            t_abc = np.stack([_rotation_sums(quad, w * omega[:, c], upto) for c in range(3)], axis=-1)
            cum_m = -np.einsum("qabp,bp->qap", t_abc[..., entries[:, 1]], minv[:, entries[:, 0]], optimize=True)
            jac[mine, :, n_b:] = np.einsum("qab,qap->qbp", r_k, cum_m, optimize=True)
    return jac.reshape(rows.size * 3, n_b + n_m)


def _quadratic_terms(q: FloatArray) -> FloatArray:
    """``(10, J)`` 1, x², y², z², xy, xz, yz, wx, wy, wz of unit quaternions ``(J, 4)``: R(q) is linear in them."""
    qw, qx, qy, qz = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    out = np.empty((10, q.shape[0]))
    out[0] = 1.0
    out[1], out[2], out[3] = qx * qx, qy * qy, qz * qz
    out[4], out[5], out[6] = qx * qy, qx * qz, qy * qz
    out[7], out[8], out[9] = qw * qx, qw * qy, qw * qz
    return out


def _rotation_sums(
    quad: FloatArray, w: FloatArray, upto: IntArray, ranges: tuple[IntArray, IntArray] | None = None
) -> FloatArray:
    """Σ w_j·R(q_j) over j < upto_i for each i ``(Q, 3, 3)``; ``ranges``: also in [first_κ, last_κ) ``(Q, K, 3, 3)``.

    ``quad`` ``(10, J)`` the :func:`_quadratic_terms` of the unit quaternions
    q_j, ``w`` ``(J,)`` weights, ``upto`` ``(Q,)`` in 0 .. J. R(q) is linear in
    those terms (:func:`imuprop.so3.quadratic_to_matrix`), so each, weighted,
    is summed once along the intervals up to the bounds.
    """
    terms = quad * w
    if ranges is None:
        sums = _sums_up_to(terms, upto)
    else:
        first, last = ranges
        hi = np.clip(upto[:, None], first[None, :], last[None, :])
        bounds, where = np.unique(np.concatenate([hi.ravel(), first]), return_inverse=True)
        at = _sums_up_to(terms, bounds)[:, where]
        sums = at[:, : hi.size].reshape(10, *hi.shape) - at[:, hi.size :][:, None, :]
    return so3.quadratic_to_matrix(*sums)


def _sums_up_to(x: FloatArray, bounds: IntArray) -> FloatArray:
    """Σ x[..., :bound] for each of ``bounds`` ``(B,)``, non-decreasing in 0 .. J: ``(..., B)`` of ``x`` ``(..., J)``.

    The pieces between consecutive bounds are summed by ``np.add.reduceat``,
    which reads ``x`` once and writes a number a piece (eight times as fast on
    10⁶ numbers as a running sum read at the bounds), then added up.
    """
    lengths = np.diff(bounds, prepend=0)
    pieces = np.zeros((*x.shape[:-1], bounds.size))
    filled = lengths > 0
    if np.any(filled):  # consecutive non-empty pieces abut, so each sums up to the next one's start
        pieces[..., filled] = np.add.reduceat(x[..., : bounds[-1]], (bounds - lengths)[filled], axis=-1)
    out: FloatArray = np.cumsum(pieces, axis=-1)
    return out


def _jacobian(theta: FloatArray, ev: _Eval, layout: _Layout, problem: FitProblem) -> FloatArray:
    """The rate parameters' columns analytically, the offset's and the rotation's by forward differences."""
    cols = [_rate_jacobian(ev, layout, problem)]
    base = ev.residual.reshape(-1)
    first = layout.n_bias + layout.n_matrix
    steps = ([2e-5] if layout.offset else []) + ([1e-5] * 3 if layout.rotation else [])
    for i, step in enumerate(steps):
        t = theta.copy()
        t[first + i] += step
        cols.append(((_evaluate(t, layout, problem).residual.reshape(-1) - base) / step)[:, None])
    return np.concatenate(cols, axis=1)


@dataclass(frozen=True)
class _Solution:
    theta: FloatArray
    evaluation: _Eval
    jacobian: FloatArray
    cost: float
    iterations: int


#: Gauss–Newton iterations of one fit at most.
MAX_ITERATIONS = 12


def fit_steps(fits: int) -> int:
    """The steps a :class:`~imuprop.progress.Progress` bar counts for ``fits`` fits: an upper bound."""
    return fits * MAX_ITERATIONS


def _gauss_newton(theta: FloatArray, layout: _Layout, problem: FitProblem, bar: Progress | None = None) -> _Solution:
    """Minimise ‖r(θ)‖²: least-squares steps on column-scaled Jacobians, halved until the cost falls.

    ``bar`` advances by one an iteration, and by the ones left when the fit stops early.
    """
    done = 0
    ev = _evaluate(theta, layout, problem)
    cost = float(np.sum(ev.residual**2))
    jac = _jacobian(theta, ev, layout, problem)
    iterations = 0
    for iterations in range(1, MAX_ITERATIONS + 1):  # noqa: B007 - the count is reported
        step = _step(jac, ev.residual.reshape(-1))
        for _ in range(12):
            trial = _evaluate(theta + step, layout, problem)
            trial_cost = float(np.sum(trial.residual**2))
            if trial_cost < cost:
                break
            step = 0.5 * step
        else:
            break
        theta, ev, improvement = theta + step, trial, (cost - trial_cost) / max(cost, 1e-300)
        cost = trial_cost
        jac = _jacobian(theta, ev, layout, problem)
        done += 1
        if bar is not None:
            bar.advance()
        if improvement < 1e-5:  # 5e-6 of the RMS error: converged for any figure reported
            break
    if bar is not None:
        bar.advance(MAX_ITERATIONS - done)
    return _Solution(theta, ev, jac, cost, iterations)


def _step(jac: FloatArray, r: FloatArray) -> FloatArray:
    """The least-squares step −J⁺·r on the column-scaled J, by the smaller of the two normal systems.

    With more parameters than residuals (knots closer than the reference's rows) the
    minimum-norm step Jᵀ(JJᵀ)⁻¹·(−r); otherwise (JᵀJ)⁻¹Jᵀ·(−r). A relative 1e-12 on the
    diagonal keeps either solvable where parameters are not determined.
    """
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0.0] = 1.0
    js = jac / norms
    if js.shape[1] > js.shape[0]:
        gram = js @ js.T
        gram[np.diag_indices_from(gram)] += 1e-12 * max(float(np.trace(gram)) / gram.shape[0], 1e-300)
        out: FloatArray = (js.T @ np.linalg.solve(gram, -r)) / norms
        return out
    normal = js.T @ js
    normal[np.diag_indices_from(normal)] += 1e-12 * max(float(np.trace(normal)) / normal.shape[0], 1e-300)
    step: FloatArray = np.linalg.solve(normal, -(js.T @ r)) / norms
    return step


def _standard_errors(sol: _Solution) -> FloatArray:
    """√diag(σ²·(JᵀJ)⁺) with σ² the residual variance per degree of freedom (NaN when underdetermined)."""
    m, p = sol.jacobian.shape
    if p >= m:
        return np.full(p, np.nan)  # more parameters than residuals: none of them is determined alone
    sigma2 = sol.cost / (m - p)
    norms = np.linalg.norm(sol.jacobian, axis=0)
    norms[norms == 0.0] = 1.0
    js = sol.jacobian / norms
    # diag((JᵀJ)⁺) from the eigen-decomposition of the symmetric JᵀJ (cheaper than an SVD of J).
    values, vectors = np.linalg.eigh(js.T @ js)
    keep = values > 1e-12 * max(float(values.max()), 1e-300)
    inv_diag = (vectors[:, keep] ** 2) @ (1.0 / values[keep])
    out: FloatArray = np.sqrt(np.maximum(inv_diag * sigma2, 0.0)) / norms
    return out


@dataclass(frozen=True)
class FitResult:
    """A fitted model, the fit's figures and every parameter with its standard error."""

    calibration: Calibration
    parameters: tuple[FitParameter, ...]
    rms_deg: float
    max_deg: float
    samples: int
    iterations: int
    offset_se_ns: float | None
    rotation_se_deg: tuple[float, float, float] | None
    residual_deg: FloatArray  # (m,) the error at each measured row at the fit


def make_problem(
    work: GyroStream,
    parts: Sequence[slice],
    reference: OrientationSeries,
    *,
    offset_ns: int,
    q_bs: FloatArray | None,
    spec: RunSpec,
    drift_mask: NDArray[np.bool_] | None,
    q0_wxyz: FloatArray | None = None,
) -> FitProblem:
    """The fit over ``work`` from the first sample the reference covers with a margin, where it has rows.

    Starting from the reference, the fit starts at the first such sample that
    is not in one of its gaps; an offset tried later that moves a gap onto it
    scores as far off as can be (:func:`_evaluate`).

    Raises:
        ReferenceDataError: fewer than 4 samples to measure the error at.
    """
    lo = int(reference.t_ns[0]) + offset_ns + (_FIT_MARGIN_NS if q0_wxyz is None else 0)
    hi = int(reference.t_ns[-1]) + offset_ns - _FIT_MARGIN_NS
    start = int(np.searchsorted(work.t_ns, lo, side="left"))
    ref = associate(reference, work.t_ns[start:], offset_ns, reference_gap_ns(reference))
    if q0_wxyz is None:  # the fit starts from the reference: at the first sample it has one at, past any gap
        covered = np.flatnonzero(np.isfinite(ref[:, 0]))
        skip = int(covered[0]) if covered.size else 0
        start, ref = start + skip, ref[skip:]
    stream = work if start == 0 else take(work, slice(start, None))  # every per-sample array: a bag's other clock too
    shifted = [slice(max(int(p.start or 0) - start, 0), int(p.stop or len(work)) - start) for p in parts]
    shifted = [p for p in shifted if p.stop > p.start]
    ok = np.isfinite(ref[:, 0]) & (stream.t_ns <= hi)
    if drift_mask is not None:
        ok &= drift_mask[start:]
    ok[0] = False
    rows = np.flatnonzero(ok)
    if rows.size > MAX_FIT_ROWS:  # evenly thinned: the fit needs the error's shape, not every sample of it
        rows = np.unique(rows[np.linspace(0, rows.size - 1, MAX_FIT_ROWS).astype(np.int64)])
    if rows.size < 4:
        raise ReferenceDataError(
            f"{reference.source}: expected 4 or more reference samples to fit a calibration model at, found {rows.size}"
        )
    q_start = np.array([1.0, 0.0, 0.0, 0.0]) if q_bs is None else np.asarray(q_bs, dtype=np.float64)
    return FitProblem(stream, shifted, reference, offset_ns, q_start, rows, spec, q0_wxyz)


def _bias_start(problem: FitProblem) -> FloatArray:
    """Mean gyro rate minus the mean rate the reference implies (in the IMU frame at the start rotation); kept."""
    if "bias" not in problem.kept:
        series = rotate_reference(problem.reference, problem.q_bs)
        x, y, w = _rate_pairs(problem.stream, series, problem.offset_ns)
        bias = np.zeros(3) if w.size == 0 else np.asarray((w @ (x - y)) / w.sum(), dtype=np.float64)
        bias.flags.writeable = False
        problem.kept["bias"] = bias
    return problem.kept["bias"]


def fit_model(
    problem: FitProblem,
    model: ModelSpec,
    *,
    offset: bool = False,
    rotation: bool = False,
    train_until_ns: int | None = None,
    errors: bool = True,
    bar: Progress | None = None,
) -> FitResult:
    """Fit ``model`` (and the offset and frame rotation where asked) to the orientation error.

    Args:
        problem: what is integrated and compared.
        model: the calibration model.
        offset: fit the time offset too.
        rotation: fit the frame rotation too.
        train_until_ns: fit only on the rows before this time (the knots span them).
        errors: compute the standard errors (NaN otherwise).
        bar: advanced by :data:`MAX_ITERATIONS` steps over the fit (:func:`fit_steps`).

    Raises:
        ConfigError: more residuals × parameters than :data:`MAX_JACOBIAN_ENTRIES`.
    """
    t = problem.stream.t_ns
    rows = problem.rows if train_until_ns is None else problem.rows[t[problem.rows] < train_until_ns]
    sub = problem.measured_at(rows)
    knots_ns = _knots(int(t[0]), int(t[rows[-1]]), model.drift_s, MAX_JACOBIAN_ENTRIES // (9 * max(rows.size, 1)))
    layout = _Layout(knots_ns, model, offset, rotation)
    if rows.size * 3 * layout.size > MAX_JACOBIAN_ENTRIES:
        raise ConfigError(
            f"bias_drift_s {model.drift_s:g}: {layout.size} parameters over {rows.size} samples is beyond "
            f"{MAX_JACOBIAN_ENTRIES:.0e} Jacobian entries; expected knots further apart",
            param="bias_drift_s",
        )
    sol = _gauss_newton(layout.start(_bias_start(sub)), layout, sub, bar)
    se = _standard_errors(sol) if errors else np.full(sol.theta.size, np.nan)
    knots, matrix, offset_ns, q_bs = layout.unpack(sol.theta, sub)
    cal = Calibration(model, layout.knots_ns, knots, matrix, offset_ns, q_bs)
    # The offset and the rotation are fitted as steps from where the fit started; reported whole.
    values = sol.theta.copy()
    first = layout.n_bias + layout.n_matrix
    if offset:
        values[first] = offset_ns * 1e-9
    if rotation:
        values[first + int(offset) : first + int(offset) + 3] = so3.quat_log(q_bs)
    params = tuple(
        FitParameter(name, float(v), float(e), unit)
        for (name, unit), v, e in zip(layout.names(), values, se, strict=True)
    )
    err = np.degrees(np.linalg.norm(sol.evaluation.residual, axis=1))
    rot_se = np.degrees(se[first + int(offset) : first + int(offset) + 3])
    return FitResult(
        calibration=cal,
        parameters=params,
        rms_deg=float(np.sqrt(np.mean(err**2))),
        max_deg=float(err.max()),
        samples=int(rows.size),
        iterations=sol.iterations,
        offset_se_ns=float(se[first] * 1e9) if offset else None,
        rotation_se_deg=(float(rot_se[0]), float(rot_se[1]), float(rot_se[2])) if rotation else None,
        residual_deg=err,
    )


def _score(problem: FitProblem, model: ModelSpec, split_ns: int, bar: Progress | None) -> ModelScore:
    """Fit on the rows before ``split_ns``; the error on both sides of it."""
    fitted = fit_model(problem, model, train_until_ns=split_ns, errors=False, bar=bar)
    cal = fitted.calibration
    k = cal.knots_ns.size
    layout = _Layout(cal.knots_ns, model, False, False)
    bias_theta = cal.bias_knots.reshape(-1) if model.fixed_bias is None else np.zeros(0)
    theta = np.concatenate([bias_theta, layout.matrix_theta(cal.matrix)])
    err = np.degrees(np.linalg.norm(_evaluate(theta, layout, problem).residual, axis=1))
    test = problem.stream.t_ns[problem.rows] >= split_ns
    return ModelScore(
        model=model.label,
        parameters=layout.size if model.fixed_bias is None else layout.n_matrix,
        knots=k,
        in_sample_rms_deg=float(np.sqrt(np.mean(err[~test] ** 2))),
        in_sample_max_deg=float(err[~test].max()),
        out_of_sample_rms_deg=float(np.sqrt(np.mean(err[test] ** 2))) if np.any(test) else math.nan,
        out_of_sample_max_deg=float(err[test].max()) if np.any(test) else math.nan,
    )


def score_models(
    problem: FitProblem, models: Sequence[ModelSpec], bar: Progress | None = None
) -> tuple[ModelScore, ...]:
    """Each model fitted on the first :data:`TRAIN_FRACTION` of the measured span, scored on the rest.

    ``bar`` is advanced as :func:`fit_model` advances it, a fit per model.
    """
    t = problem.stream.t_ns[problem.rows]
    split = int(t[0] + round(TRAIN_FRACTION * float(t[-1] - t[0])))
    if np.count_nonzero(t < split) < 4 or np.count_nonzero(t >= split) < 1:
        return ()
    return tuple(_score(problem, m, split, bar) for m in models)


def candidate_models(chosen: ModelSpec) -> list[ModelSpec]:
    """The models scored against each other: every ``fit`` choice, with and without the chosen drift."""
    drifts: list[float | None] = [None] if chosen.drift_s is None else [None, chosen.drift_s]
    return [ModelSpec(f, d, chosen.fixed_bias) for d in drifts for f in FitModel]


def calibration_info(fitted: FitResult, scores: Sequence[ModelScore]) -> CalibrationInfo:
    """The report's ``calibration`` block."""
    scored = [s for s in scores if math.isfinite(s.out_of_sample_rms_deg)]
    best = min(scored, key=lambda s: s.out_of_sample_rms_deg).model if scored else None
    model = fitted.calibration.model
    return CalibrationInfo(
        fit=model.fit.value,
        bias_drift_s=model.drift_s,
        knots=int(fitted.calibration.knots_ns.size),
        parameters=fitted.parameters,
        rms_deg=fitted.rms_deg,
        max_deg=fitted.max_deg,
        samples=fitted.samples,
        iterations=fitted.iterations,
        train_fraction=TRAIN_FRACTION,
        scores=tuple(scores),
        best_out_of_sample=best,
    )


__all__ = [
    "MAX_ITERATIONS",
    "Calibration",
    "FitProblem",
    "FitResult",
    "ModelSpec",
    "calibration_info",
    "candidate_models",
    "coarse_time_offset",
    "fit_model",
    "fit_steps",
    "frame_info",
    "make_problem",
    "rate_frame_rotation",
    "reference_rates",
    "rotate_reference",
    "score_models",
]
