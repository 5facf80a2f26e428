"""Frozen data model shared by every stage of imuprop.

Conventions (see the README's table; they hold for every array here):

* time: ``int64`` nanoseconds, arrays named ``t_ns``;
* angular rate: rad/s, ``(N, 3) float64``, body frame b unless stated;
* orientation: unit Hamilton quaternion q_ib, scalar first ``(w, x, y, z)``,
  mapping body coordinates to world coordinates, p_i = R(q_ib) · p_b;
* Euler angles: ZYX, R = Rz(yaw)·Ry(pitch)·Rx(roll), stored ``(roll, pitch, yaw)``.

Arrays are stored read-only so that a frozen dataclass really is immutable.
Constructors check dtype and shape and raise :class:`~imuprop.errors.InputError`
with a message naming what was expected and what was found.
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuprop._version import __version__
from imuprop.errors import InputError

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

SCHEMA_VERSION = 1


def frozen(array: NDArray[Any]) -> NDArray[Any]:
    """A read-only C-contiguous view of ``array``: no copy where it is contiguous; the caller's keeps its flags."""
    view = np.ascontiguousarray(array).view()
    view.flags.writeable = False
    return view


_INT64_MAX = 2**63 - 1


def as_time_ns(values: Any, name: str = "t_ns") -> IntArray:
    """Check and freeze a 1-D int64 nanosecond time array.

    Args:
        values: array-like of integers; floats are refused because they would
            have lost nanoseconds already.
        name: field name used in the error message.

    Returns:
        A read-only ``(N,) int64`` array. One this function returned is
        returned as it is, not checked again (a trajectory's stamps are its
        stream's): read-only, it holds the values checked.
    """
    if isinstance(values, np.ndarray) and _CHECKED_TIMES.get(id(values)) is values:
        return values
    array = np.asarray(values)
    if array.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array of int64 nanoseconds, found shape {array.shape}")
    if array.size and not np.issubdtype(array.dtype, np.integer):
        raise InputError(f"{name}: expected int64 nanoseconds, found dtype {array.dtype}")
    if array.size and np.issubdtype(array.dtype, np.unsignedinteger) and int(array.max()) > _INT64_MAX:
        raise InputError(f"{name}: expected stamps within int64 nanoseconds, found {int(array.max())}")
    array = array.astype(np.int64, copy=False)
    if array.size and int(array.max()) - int(array.min()) > _INT64_MAX:
        # Every difference of two stamps must fit int64 too, or dt would wrap.
        raise InputError(
            f"{name}: expected stamps spanning less than 2^63 ns, found {int(array.min())}..{int(array.max())}"
        )
    checked = frozen(array)
    _CHECKED_TIMES[id(checked)] = checked
    return checked


#: The arrays :func:`as_time_ns` returned, while they live.
_CHECKED_TIMES: weakref.WeakValueDictionary[int, IntArray] = weakref.WeakValueDictionary()


def as_float_array(values: Any, width: int | None, name: str, length: int | None = None) -> FloatArray:
    """Check and freeze a float64 array of shape ``(N,)`` or ``(N, width)``."""
    array = np.asarray(values, dtype=np.float64)
    expected = (length if length is not None else "N",) + ((width,) if width is not None else ())
    ndim = 1 if width is None else 2
    if array.ndim != ndim or (width is not None and array.shape[1] != width):
        raise InputError(f"{name}: expected shape {expected}, found {array.shape}")
    if length is not None and array.shape[0] != length:
        raise InputError(f"{name}: expected {length} rows to match t_ns, found {array.shape[0]}")
    return frozen(array)


@dataclass(frozen=True)
class Event:
    """Something worth telling the user about, over a time interval.

    Attributes:
        kind: short tag, e.g. ``gap``, ``duplicate``, ``backwards``, ``nonfinite``,
            ``saturation``, ``units``, ``gimbal_lock``, ``truncated``, ``corrupt``.
        t0_ns: start of the interval, int64 ns (same clock as the stream).
        t1_ns: end of the interval, int64 ns, ``>= t0_ns``.
        detail: one human sentence.
        data: machine-readable extras (counts, indices, values); JSON-safe scalars.
    """

    kind: str
    t0_ns: int
    t1_ns: int
    detail: str
    data: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "t0_ns", int(self.t0_ns))
        object.__setattr__(self, "t1_ns", int(self.t1_ns))
        if self.t1_ns < self.t0_ns:
            raise InputError(f"event {self.kind}: expected t1_ns >= t0_ns, found {self.t0_ns} > {self.t1_ns}")

    def to_dict(self) -> dict[str, Any]:
        """The report's event object: kind, t0_ns, t1_ns, detail (and data when present)."""
        out: dict[str, Any] = {"kind": self.kind, "t0_ns": self.t0_ns, "t1_ns": self.t1_ns, "detail": self.detail}
        if self.data:
            out["data"] = dict(self.data)
        return out


@dataclass(frozen=True)
class OrientationSeries:
    """A sampled orientation q_ib(t), e.g. a ground truth or an onboard estimate.

    Attributes:
        t_ns: ``(M,) int64`` strictly increasing sample times.
        quat_wxyz: ``(M, 4) float64`` unit quaternions q_ib, scalar first.
        source: where it came from (file path, ``topic``, ``LOG:orientation``).
        skipped_nonfinite: rows dropped by the reader because they held NaN/inf.
        events: damage found while reading it (``truncated``, ``corrupt``), on the series' clock.
        dropped_duplicates: rows dropped by the reader because an earlier row had the same stamp.
        unsorted: places where the rows as stored stepped back in time (the reader sorted them).
    """

    t_ns: IntArray
    quat_wxyz: FloatArray
    source: str
    skipped_nonfinite: int = 0
    events: tuple[Event, ...] = ()
    dropped_duplicates: int = 0
    unsorted: int = 0

    def __post_init__(self) -> None:
        t_ns = as_time_ns(self.t_ns, f"{self.source}: reference t_ns")
        quat = as_float_array(self.quat_wxyz, 4, f"{self.source}: reference quat_wxyz", t_ns.size)
        if t_ns.size == 0:
            raise InputError(f"{self.source}: expected at least one reference orientation, found none")
        if t_ns.size > 1 and not np.all(np.diff(t_ns) > 0):
            bad = int(np.argmax(np.diff(t_ns) <= 0)) + 1
            raise InputError(
                f"{self.source}: expected strictly increasing reference times, "
                f"found t_ns[{bad}]={t_ns[bad]} after {t_ns[bad - 1]}"
            )
        object.__setattr__(self, "t_ns", t_ns)
        object.__setattr__(self, "quat_wxyz", quat)
        object.__setattr__(self, "events", tuple(self.events))

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass(frozen=True)
class GyroStream:
    """A gyroscope stream as read from a log.

    ``t_ns`` is as recorded: readers do not sort or drop anything. The timing
    stage (:mod:`imuprop.quality`) checks it and repairs it by an explicit policy;
    integration requires ``t_ns`` strictly increasing and finite rates.

    Attributes:
        t_ns: ``(N,) int64`` sample times from ``time_source``.
        omega_b: ``(N, 3) float64`` angular rate in rad/s. Body frame by convention;
            a log whose rates are world-frame rates is integrated with
            ``omega_frame="world"``, the array is the same.
        source: path of the log.
        format: ``csv``, ``ros1``, ``ros2``, ``mcap`` or ``sim``.
        topic: topic or channel name, ``None`` for tables.
        frame_id: the messages' ``header.frame_id`` when there is one.
        time_source: ``header`` (message stamps), ``log`` (record time) or ``file``.
        reference: an orientation carried by the log itself, when valid.
        accel: ``(N, 3) float64`` specific force in m/s² when the log has it.
        alt_t_ns: ``(N,) int64`` the other clock (record time when reading header
            stamps and vice versa), kept so the transport delay can be inspected.
        dtheta_b: ``(N, 3) float64`` rotation increments in rad when the log
            holds delta angles: row k is ∫ω dt over [t_{k-1}, t_k] as the sensor
            integrated it (row 0 covers the interval before the first stamp and
            is not used). ``omega_b`` then holds each interval's mean rate,
            Δθ_k / (t_k − t_{k-1}) (row 0 repeats row 1), for the checks and views;
            integration uses the increments themselves.
        events: anomalies found while reading (``truncated``, ``corrupt``, ``units``).
        meta: reader-specific facts for ``imuprop info`` (columns, units, counts).
    """

    t_ns: IntArray
    omega_b: FloatArray
    source: str
    format: str
    topic: str | None = None
    frame_id: str | None = None
    time_source: str = "file"
    reference: OrientationSeries | None = None
    accel: FloatArray | None = None
    alt_t_ns: IntArray | None = None
    events: tuple[Event, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)
    dtheta_b: FloatArray | None = None

    def __post_init__(self) -> None:
        t_ns = as_time_ns(self.t_ns, f"{self.source}: t_ns")
        object.__setattr__(self, "t_ns", t_ns)
        object.__setattr__(self, "omega_b", as_float_array(self.omega_b, 3, f"{self.source}: omega_b", t_ns.size))
        if self.accel is not None:
            object.__setattr__(self, "accel", as_float_array(self.accel, 3, f"{self.source}: accel", t_ns.size))
        if self.alt_t_ns is not None:
            alt = as_time_ns(self.alt_t_ns, f"{self.source}: alt_t_ns")
            if alt.size != t_ns.size:
                raise InputError(f"{self.source}: alt_t_ns: expected {t_ns.size} stamps, found {alt.size}")
            object.__setattr__(self, "alt_t_ns", alt)
        if self.dtheta_b is not None:
            dtheta = as_float_array(self.dtheta_b, 3, f"{self.source}: dtheta_b", t_ns.size)
            object.__setattr__(self, "dtheta_b", dtheta)
        object.__setattr__(self, "events", tuple(self.events))

    def __len__(self) -> int:
        return int(self.t_ns.size)

    def replace(self, **changes: Any) -> GyroStream:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def mean_rates(t_ns: IntArray, dtheta_b: FloatArray) -> FloatArray:
    """Each interval's mean rate Δθ_k / (t_k − t_{k-1}) in rad/s, ``(N, 3)``; row 0 repeats row 1.

    What :attr:`GyroStream.omega_b` holds for a stream of rotation increments.
    A non-positive interval gives a non-finite rate there, which the quality
    stage reports with the stamps.
    """
    d = np.asarray(dtheta_b, dtype=np.float64)
    out = np.empty_like(d)
    if d.shape[0] < 2:
        out[:] = np.nan
        return out
    with np.errstate(divide="ignore", invalid="ignore"):
        out[1:] = d[1:] / (np.diff(np.asarray(t_ns, dtype=np.int64)).astype(np.float64) * 1e-9)[:, None]
    out[0] = out[1]
    return out


@dataclass(frozen=True)
class Trajectory:
    """The orientation one integration run produced.

    Attributes:
        t_ns: ``(N,) int64`` the stream's sample times.
        quat_wxyz: ``(N, 4) float64`` q_ib at each sample, scalar first. For the
            matrix and Euler methods this is the state converted to a quaternion;
            for the quaternion method it is the state itself (its norm may drift
            from 1 when re-normalisation is off).
        method: ``quat``, ``matrix`` or ``euler``.
        solver: ``exp``, ``rk4`` or ``forward``.
        omega_model: ``zoh``, ``linear`` or ``cubic``.
        omega_frame: ``body`` or ``world``.
        renormalize: the policy used (``every``, ``never`` or an interval ``N``).
        norm_error: ``(N,)`` ‖q‖ − 1 of the state before any re-normalisation at
            that sample (quaternion method), else ``None``.
        orthogonality_error: ``(N,)`` ‖RᵀR − I‖_F of the state (matrix method).
        det_error: ``(N,)`` det R − 1 of the state (matrix method).
        euler_rpy_rad: ``(N, 3)`` the integrated (roll, pitch, yaw) state in rad,
            not wrapped (Euler method), else ``None``.
        events: events produced while integrating (``gimbal_lock``).
        samples_per_s: integration throughput measured for this run.
    """

    t_ns: IntArray
    quat_wxyz: FloatArray
    method: str
    solver: str
    omega_model: str
    omega_frame: str = "body"
    renormalize: str = "every"
    norm_error: FloatArray | None = None
    orthogonality_error: FloatArray | None = None
    det_error: FloatArray | None = None
    euler_rpy_rad: FloatArray | None = None
    events: tuple[Event, ...] = ()
    samples_per_s: float = float("nan")

    def __post_init__(self) -> None:
        t_ns = as_time_ns(self.t_ns, "trajectory t_ns")
        object.__setattr__(self, "t_ns", t_ns)
        n = t_ns.size
        object.__setattr__(self, "quat_wxyz", as_float_array(self.quat_wxyz, 4, "trajectory quat_wxyz", n))
        for name in ("norm_error", "orthogonality_error", "det_error"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, as_float_array(value, None, f"trajectory {name}", n))
        if self.euler_rpy_rad is not None:
            object.__setattr__(self, "euler_rpy_rad", as_float_array(self.euler_rpy_rad, 3, "trajectory euler", n))
        object.__setattr__(self, "events", tuple(self.events))

    def __len__(self) -> int:
        return int(self.t_ns.size)

    @property
    def label(self) -> str:
        """``method/solver/omega`` as used in tables and entity paths."""
        return f"{self.method}/{self.solver}/{self.omega_model}"


# --- report (schema_version 1, described in docs/design.md) -----------------------


@dataclass(frozen=True)
class InputInfo:
    """Where the stream came from: ``input`` block of the report."""

    path: str
    format: str
    topic: str | None
    time_source: str

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md``."""
        return dataclasses.asdict(self)


def _without_none(items: dict[str, Any]) -> dict[str, Any]:
    """Optional report entries are left out rather than written as null."""
    return {k: v for k, v in items.items() if v is not None}


@dataclass(frozen=True)
class StreamSummary:
    """The ``stream`` block of the report: what the raw stream looked like.

    Attributes:
        jitter: the dt percentiles and the share of intervals off the median
            (:func:`imuprop.quality.jitter_stats`).
        repairs: per (kind, action), how many events and samples a repair touched.
        implausible: samples beyond the rates a gyro can measure.
        time_order: ``as read``, or ``sorted`` when the statistics are of the
            samples sorted by time because the raw stream steps back.
        policy: the repair policy's fields, when a policy was applied.
    """

    samples: int
    t0_ns: int
    t1_ns: int
    duration_s: float
    rate_hz: float
    dt_min_ns: int
    dt_median_ns: int
    dt_max_ns: int
    gaps: int = 0
    duplicates: int = 0
    backwards: int = 0
    nonfinite: int = 0
    saturated: int = 0
    jitter: Mapping[str, Any] = field(default_factory=dict)
    repairs: tuple[Mapping[str, Any], ...] = ()
    implausible: int = 0
    time_order: str = "as read"
    policy: Mapping[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md``."""
        out: dict[str, Any] = {
            "samples": self.samples,
            "t0_ns": self.t0_ns,
            "t1_ns": self.t1_ns,
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "dt_ns": {"min": self.dt_min_ns, "median": self.dt_median_ns, "max": self.dt_max_ns},
            "gaps": self.gaps,
            "duplicates": self.duplicates,
            "backwards": self.backwards,
            "nonfinite": self.nonfinite,
            "saturated": self.saturated,
            "jitter": dict(self.jitter),
            "repairs": [dict(r) for r in self.repairs],
            "implausible": self.implausible,
            "time_order": self.time_order,
        }
        return out | _without_none({"policy": None if self.policy is None else dict(self.policy)})


@dataclass(frozen=True)
class BiasInfo:
    """The ``bias`` block: which bias was subtracted from ω and why.

    Attributes:
        mode: ``none``, ``static``, ``fit`` or ``given``.
        rad_s: the bias, rad/s, body frame.
        still_intervals_ns: ``static``: the still intervals it was averaged over.
        iterations: ``fit``: Gauss–Newton iterations.
        rms_deg: ``fit``: RMS geodesic error at the fitted bias, degrees.
        samples: ``fit``: reference samples the fit used.
        fit_run: ``fit``: the ``method/solver/omega`` integrated by the fit.
    """

    mode: str
    rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    still_intervals_ns: tuple[tuple[int, int], ...] = ()
    iterations: int | None = None
    rms_deg: float | None = None
    samples: int | None = None
    fit_run: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md``."""
        out: dict[str, Any] = {
            "mode": self.mode,
            "rad_s": [float(v) for v in self.rad_s],
            "still_intervals_ns": [[int(a), int(b)] for a, b in self.still_intervals_ns],
        }
        fit = {"iterations": self.iterations, "rms_deg": self.rms_deg, "samples": self.samples, "fit_run": self.fit_run}
        return out | _without_none(fit)


def _block(value: Any) -> Any:
    """A typed block as JSON-safe values: dataclasses as dicts without their ``None`` entries, tuples as lists."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _without_none({f.name: _block(getattr(value, f.name)) for f in dataclasses.fields(value)})
    if isinstance(value, tuple | list):
        return [_block(v) for v in value]
    return value


@dataclass(frozen=True)
class TimeOffsetInfo:
    """The ``reference.time_offset`` block: how ``time_offset_ns`` was estimated (``time_offset="auto"``).

    Attributes:
        mode: ``auto``.
        coarse_ns: the cross-correlation's offset, ns.
        correlation: the correlation of the rate magnitudes at its peak (−1 … 1).
        motion_rad_s: RMS rate magnitude the reference implies: how much motion supported it.
        max_ns: the ± range searched, ns.
        refined: whether the joint fit refined it (``time_offset_ns`` is then the fit's value).
        standard_error_ns: the joint fit's standard error of the offset, ns.
        note: why the coarse value was kept, when it was.
    """

    mode: str
    coarse_ns: int
    correlation: float
    motion_rad_s: float
    max_ns: int
    refined: bool = False
    standard_error_ns: float | None = None
    note: str | None = None


@dataclass(frozen=True)
class FrameRotationInfo:
    """The ``reference.frame_rotation`` block: q_bs, the reference's body frame relative to the IMU frame.

    The reference's q_ib is compared as q_ib ⊗ q_bs (p_b = R_bs·p_s).

    Attributes:
        mode: ``auto`` (estimated) or ``given``.
        rpy_deg: q_bs as ZYX (roll, pitch, yaw), degrees.
        quat_wxyz: q_bs, scalar first.
        rate_fit_rpy_deg: ``auto``: the rate-pair (Kabsch) estimate before the orientation fit refined it.
        rate_pairs: ``auto``: reference intervals the rate fit used.
        standard_error_deg: ``auto``: the joint fit's standard error per axis of the rotation vector, degrees.
    """

    mode: str
    rpy_deg: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rate_fit_rpy_deg: tuple[float, float, float] | None = None
    rate_pairs: int | None = None
    standard_error_deg: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ReferenceInfo:
    """The ``reference`` block: what the drift was measured against.

    Attributes:
        source: file or topic.
        samples: rows of the series.
        skipped_nonfinite: rows the reader dropped as non-finite.
        outside_span: gyro samples outside the reference's span.
        inside_gaps: gyro samples inside a hole between reference rows.
        associated: gyro samples with a reference value.
        max_gap_ns: the interval between rows beyond which it is not slerped.
        time_offset_ns: added to the reference's stamps.
        dropped_duplicates: rows the reader dropped for a repeated stamp.
        unsorted: places where the rows as stored stepped back in time.
        drift_at: ``gyro_samples``, or ``reference_stamps`` for a sparse reference.
        drift_samples: samples the drift is measured at.
        spacing_ratio: median reference spacing over the median gyro spacing.
    """

    source: str
    samples: int
    skipped_nonfinite: int = 0
    outside_span: int = 0
    inside_gaps: int = 0
    associated: int = 0
    max_gap_ns: int | None = None
    time_offset_ns: int = 0
    dropped_duplicates: int = 0
    unsorted: int = 0
    drift_at: str = "gyro_samples"
    drift_samples: int = 0
    spacing_ratio: float | None = None
    time_offset: TimeOffsetInfo | None = None
    frame_rotation: FrameRotationInfo | None = None

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md`` (the estimate blocks only when present)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for name in ("time_offset", "frame_rotation"):
            value = out.pop(name)
            if value is not None:
                out[name] = _block(value)
        return out


@dataclass(frozen=True)
class Drift:
    """Geodesic error of a run against a reference or another run, in degrees.

    ``against`` names what it was measured against: ``reference`` or the label of
    the run used as the yardstick (``run:quat/exp/cubic``). ``tilt`` and
    ``heading`` hold the same figures for the two parts of the error
    (:func:`imuprop.metrics.attitude_error`); ``samples`` and ``duration_s``
    are what it was measured over. ``gaps_deg`` is what the error grew by
    across the stream's bridged gaps, summed (from the last sample before each
    to the first after it), or ``None`` where none was measured across.
    """

    against: str
    final_deg: float
    max_deg: float
    rms_deg: float
    rate_deg_per_min: float
    tilt: Mapping[str, float] = field(default_factory=dict)
    heading: Mapping[str, float] = field(default_factory=dict)
    samples: int = 0
    duration_s: float = 0.0
    gaps_deg: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md``."""
        out = dataclasses.asdict(self)
        out["tilt"], out["heading"] = dict(self.tilt), dict(self.heading)
        return out


@dataclass(frozen=True)
class PredictedDrift:
    """The orientation error a noise model predicts over a run: ``bound_deg`` ``(N,)`` (3σ) at ``t_ns`` ``(N,)``."""

    t_ns: IntArray
    bound_deg: FloatArray

    def __post_init__(self) -> None:
        t_ns = as_time_ns(self.t_ns, "predicted drift t_ns")
        object.__setattr__(self, "t_ns", t_ns)
        object.__setattr__(self, "bound_deg", as_float_array(self.bound_deg, None, "predicted drift", t_ns.size))


@dataclass(frozen=True)
class RunResult:
    """One entry of ``runs``: a trajectory summarised.

    ``yardstick`` marks the run the others were measured against when there is
    no reference. ``predicted_drift`` is the noise envelope over the run (with
    a noise model), for figures; the JSON carries the ``envelope`` block instead.
    """

    method: str
    solver: str
    omega: str
    samples_per_s: float
    final_quat_wxyz: tuple[float, float, float, float]
    drift: Drift | None
    max_norm_error: float | None = None
    max_orthogonality_error: float | None = None
    events: tuple[Event, ...] = ()
    yardstick: bool = False
    predicted_drift: PredictedDrift | None = None

    @property
    def label(self) -> str:
        """``method/solver/omega``."""
        return f"{self.method}/{self.solver}/{self.omega}"

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict, keys as in ``docs/design.md``."""
        out: dict[str, Any] = {
            "method": self.method,
            "solver": self.solver,
            "omega": self.omega,
            "samples_per_s": self.samples_per_s,
            "final_quat_wxyz": [float(v) for v in self.final_quat_wxyz],
            "drift": self.drift.to_dict() if self.drift is not None else None,
            "numerical": {
                "max_norm_error": self.max_norm_error,
                "max_orthogonality_error": self.max_orthogonality_error,
            },
            "events": [e.to_dict() for e in self.events],
        }
        if self.yardstick:
            out["yardstick"] = True
        return out


@dataclass(frozen=True)
class AlignmentInfo:
    """The ``alignment`` block: where and from which orientation the runs started.

    Attributes:
        mode: ``initial`` (from the reference) or ``none`` (from ``initial``).
        t_ns: the first integrated sample's time.
        quat_wxyz: the orientation there, q_ib, scalar first.
        excluded_before: samples before it that were not integrated.
    """

    mode: str
    t_ns: int
    quat_wxyz: tuple[float, float, float, float]
    excluded_before: int = 0

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict."""
        return {
            "mode": self.mode,
            "t_ns": self.t_ns,
            "quat_wxyz": list(self.quat_wxyz),
            "excluded_before": self.excluded_before,
        }


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter: its value and its standard error from the fit's Jacobian."""

    name: str
    value: float
    standard_error: float
    unit: str


@dataclass(frozen=True)
class ModelScore:
    """A calibration model fitted on the first part of the overlap and scored on both parts.

    Attributes:
        model: ``bias``, ``bias+scale`` or ``full``, with ``, drift N s``.
        parameters: parameters fitted.
        knots: knots of its bias (1: a constant bias).
        in_sample_rms_deg: RMS error over the rows it was fitted on.
        in_sample_max_deg: largest error there.
        out_of_sample_rms_deg: RMS error over the rows after them, which it never saw.
        out_of_sample_max_deg: largest error there.
    """

    model: str
    parameters: int
    knots: int
    in_sample_rms_deg: float
    in_sample_max_deg: float
    out_of_sample_rms_deg: float
    out_of_sample_max_deg: float


@dataclass(frozen=True)
class CalibrationInfo:
    """The ``calibration`` block: the gyro model fitted to the reference, and how well models predict.

    Attributes:
        fit: ``bias``, ``bias+scale`` or ``full``.
        bias_drift_s: knot spacing of the piecewise-linear bias, s (``None``: constant).
        knots: knots of the bias.
        parameters: every parameter with its standard error.
        rms_deg: RMS error at the fit over the whole overlap.
        max_deg: largest error there.
        samples: samples the error was measured at.
        iterations: Gauss–Newton iterations.
        train_fraction: share of the overlap the scored fits saw.
        scores: every candidate model, fitted on that share and scored on the rest.
        best_out_of_sample: the model with the least RMS error out of sample.
    """

    fit: str
    bias_drift_s: float | None
    knots: int
    parameters: tuple[FitParameter, ...]
    rms_deg: float
    max_deg: float
    samples: int
    iterations: int
    train_fraction: float
    scores: tuple[ModelScore, ...] = ()
    best_out_of_sample: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict."""
        out: dict[str, Any] = _block(self)
        out["bias_drift_s"] = self.bias_drift_s
        return out


@dataclass(frozen=True)
class NoiseModel:
    """Gyro noise coefficients (per axis, or one value for all axes).

    Attributes:
        arw_rad_sqrt_s: angle random walk N, rad/√s (white rate noise density).
        bias_instability_rad_s: bias instability B, rad/s (flicker floor / 0.664).
        rate_random_walk: rate random walk K, rad/s/√s.
        source: where the figures came from (a file, or ``options``).
    """

    arw_rad_sqrt_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_instability_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rate_random_walk: tuple[float, float, float] = (0.0, 0.0, 0.0)
    source: str = "options"


@dataclass(frozen=True)
class EnvelopeInfo:
    """The ``envelope`` block: the orientation error the noise model predicts over the run, and the drift left.

    Attributes:
        noise: the coefficients used.
        duration_s: the span the envelope is evaluated over.
        sigma1_deg: the 1σ angle error at its end, degrees.
        sigma3_deg: 3σ.
        run: the run whose drift is judged.
        final_deg: its error at the end, after the bias model.
        verdict: ``inside 1σ``, ``inside 3σ`` or ``outside 3σ``.
        statement: one sentence saying so.
    """

    noise: NoiseModel
    duration_s: float
    sigma1_deg: float
    sigma3_deg: float
    run: str
    final_deg: float
    verdict: str
    statement: str

    def to_dict(self) -> dict[str, Any]:
        """This block as a JSON-safe dict."""
        out: dict[str, Any] = _block(self)
        return out


@dataclass(frozen=True)
class Report:
    """Everything one command found, in the report schema of ``docs/design.md`` (version 1).

    Attributes:
        alignment: where the runs started.
        drift_against: ``reference``, ``run:LABEL`` (the yardstick) or ``None``.
        drift_note: what the drift figures mean when they are not errors.
        timings_s: wall-clock seconds per stage (read, quality, bias, each
            run's integration, metrics, each writer), when they were measured.
    """

    input: InputInfo
    stream: StreamSummary
    bias: BiasInfo
    reference: ReferenceInfo | None
    runs: tuple[RunResult, ...]
    events: tuple[Event, ...] = ()
    alignment: AlignmentInfo | None = None
    drift_against: str | None = None
    drift_note: str | None = None
    calibration: CalibrationInfo | None = None
    envelope: EnvelopeInfo | None = None
    timings_s: Mapping[str, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The whole report as a JSON-safe dict."""
        out: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "imuprop_version": __version__,
            "input": self.input.to_dict(),
            "stream": self.stream.to_dict(),
            "bias": self.bias.to_dict(),
            "reference": self.reference.to_dict() if self.reference is not None else None,
            "runs": [r.to_dict() for r in self.runs],
            "events": [e.to_dict() for e in self.events],
        }
        if self.alignment is not None:
            out["alignment"] = self.alignment.to_dict()
        out["drift_against"] = self.drift_against
        if self.drift_note is not None:
            out["drift_note"] = self.drift_note
        if self.calibration is not None:
            out["calibration"] = self.calibration.to_dict()
        if self.envelope is not None:
            out["envelope"] = self.envelope.to_dict()
        if self.timings_s is not None:
            out["timings_s"] = {k: round(v, 6) for k, v in self.timings_s.items()}
        return out
