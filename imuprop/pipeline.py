"""The whole flow, as plain functions: stream → timing → reference → bias → runs → drift → report.

:func:`run` is what ``imuprop integrate``, ``compare`` and ``view`` call; it
returns the trajectories and per-sample errors beside the :class:`Report`, so
that writers (files, Rerun) need not compute anything again.

Association and alignment, precisely:

* the reference is slerped at every gyro timestamp inside its span (its
  stamps shifted by ``time_offset_ns``); samples outside the span, and samples
  inside an interval between reference rows longer than
  :data:`REFERENCE_GAP_FACTOR` × its median spacing (where rows were missing or
  skipped as non-finite), get no reference value and are counted;
* ``align="initial"`` starts every run from the reference at the first gyro
  sample that has a reference value, and integrates from that sample on (the
  samples before it are excluded and counted); ``align="none"`` integrates
  the whole stream from ``initial``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Context, Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.bias import fit_bias, given_bias, parse_bias, static_bias
from imuprop.errors import ConfigError, InputError, ReferenceDataError
from imuprop.integration import (
    DEFAULT_METHOD,
    DEFAULT_OMEGA,
    VALID_COMBINATIONS,
    Method,
    OmegaModel,
    Solver,
    default_solver,
    integrate,
    parse_initial,
)
from imuprop.metrics import AttitudeError, attitude_error, drift, gimbal_departures, most_accurate, numerical_drift
from imuprop.model import (
    BiasInfo,
    Event,
    GyroStream,
    InputInfo,
    OrientationSeries,
    ReferenceInfo,
    Report,
    RunResult,
    Trajectory,
)
from imuprop.timing import TimingPolicy, integrate_segments, repair, segments, summarize, take

FloatArray = NDArray[np.float64]

REFERENCE_GAP_FACTOR = 1.5
"""An interval between reference rows longer than this × their median spacing is a hole, not slerped across."""

ALIGN_MODES = ("auto", "initial", "none")

_INT64 = np.iinfo(np.int64)


def parse_time_offset_ns(text: str) -> int:
    """Read ``--time-offset``: decimal seconds, exactly to int64 nanoseconds.

    The text is parsed as a decimal (never through float seconds, which would
    lose nanoseconds beyond ~10⁷ s); digits beyond a nanosecond round half away
    from zero. Exponent notation (``1.5e-3``) is accepted.

    Raises:
        ConfigError: not a finite number, or outside the int64 nanosecond range.
    """
    try:
        value = Decimal(str(text).strip())
    except InvalidOperation:
        value = Decimal("NaN")
    if not value.is_finite():
        raise ConfigError(f"--time-offset {text}: expected a finite number of seconds such as -0.25")
    # More than 10¹¹ s (a few thousand years) can only overflow; checked before scaling the exponent.
    ns = 0 if value.is_zero() else None
    if ns is None and value.adjusted() <= 11:
        ctx = Context(prec=len(value.as_tuple().digits) + 12, rounding=ROUND_HALF_UP)
        ns = int(value.scaleb(9, context=ctx).to_integral_value(context=ctx))
    if ns is None or not _INT64.min <= ns <= _INT64.max:
        raise ConfigError(
            f"--time-offset {text}: expected seconds within ±{_INT64.max / 1e9:.4g} (the int64 nanosecond range)"
        )
    return ns


def _check_offset(time_offset_ns: object) -> int:
    if isinstance(time_offset_ns, bool) or not isinstance(time_offset_ns, (int, np.integer)):
        raise ConfigError(
            f"time_offset_ns: expected an integer number of nanoseconds, found {time_offset_ns!r} "
            "(parse_time_offset_ns reads seconds from text)"
        )
    off = int(time_offset_ns)
    if not _INT64.min <= off <= _INT64.max:
        raise ConfigError(f"time_offset_ns: expected a value in the int64 range, found {off}")
    return off


def default_omega(solver: str) -> str:
    """The ω model a solver gets when none is named.

    :data:`imuprop.integration.DEFAULT_OMEGA` (cubic), except ``zoh`` for
    ``forward``: forward Euler reads ω only at each interval's start, where
    every ω model agrees, so the integrator accepts only ``zoh`` with it.
    """
    return OmegaModel.ZOH.value if solver == Solver.FORWARD.value else DEFAULT_OMEGA.value


@dataclass(frozen=True)
class RunSpec:
    """One (method, solver, ω model) combination to run."""

    method: str
    solver: str
    omega: str

    @property
    def label(self) -> str:
        """``method/solver/omega``."""
        return f"{self.method}/{self.solver}/{self.omega}"

    @classmethod
    def parse(cls, text: str) -> RunSpec:
        """Parse ``method/solver/omega`` (e.g. ``quat/exp/cubic``).

        ``method`` or ``method/solver`` alone take the defaults for what is
        left out (:meth:`with_defaults`): ``quat/forward`` is ``quat/forward/zoh``.
        """
        parts = [p.strip().lower() for p in text.strip().split("/")]
        if not 1 <= len(parts) <= 3 or not all(parts):
            raise ConfigError(f"run {text!r}: expected METHOD/SOLVER/OMEGA such as quat/exp/cubic")
        if parts[0] not in tuple(m.value for m in Method):
            raise ConfigError(f"run {text!r}: unknown method {parts[0]!r}; expected quat, matrix or euler")
        return cls.with_defaults(*parts)

    @classmethod
    def with_defaults(cls, method: str | None = None, solver: str | None = None, omega: str | None = None) -> RunSpec:
        """The run that ``--method``, ``--solver`` and ``--omega`` name, defaults for those not given.

        The method defaults to :data:`imuprop.integration.DEFAULT_METHOD`, the
        solver to the method's (:func:`imuprop.integration.default_solver`), the ω
        model to :func:`default_omega` of the solver.
        """
        m = method or DEFAULT_METHOD.value
        s = solver or default_solver(m)
        return cls(m, s, omega or default_omega(s))


DEFAULT_RUN = RunSpec.with_defaults()
"""What ``imuprop integrate`` runs unless told otherwise."""

DEFAULT_RUNS: tuple[RunSpec, ...] = tuple(RunSpec.with_defaults(m.value) for m in Method)
"""What ``imuprop compare`` runs unless ``--runs`` says otherwise: every method, its default solver and ω model."""


def parse_runs(text: str) -> tuple[RunSpec, ...]:
    """Read ``--runs``: comma-separated specs (see :meth:`RunSpec.parse`), ``default`` or ``all``.

    ``all`` is every valid (method, solver, ω model) combination.
    """
    out: list[RunSpec] = []
    for item in (p.strip() for p in text.split(",")):
        if item == "default":
            out.extend(DEFAULT_RUNS)
        elif item == "all":
            out.extend(RunSpec(*c) for c in VALID_COMBINATIONS)
        elif item:
            out.append(RunSpec.parse(item))
    if not out:
        raise ConfigError(f"--runs {text!r}: expected METHOD[/SOLVER[/OMEGA]],... or default or all")
    return tuple(dict.fromkeys(out))


@dataclass(frozen=True)
class RunOutput:
    """A run's trajectory, its summary and its per-sample error in degrees.

    ``error_deg`` is ``(N,)`` against what ``result.drift.against`` names, NaN
    where that yardstick has no value (outside the reference's span).
    ``error`` holds the same error in rad split into tilt and heading
    (:func:`imuprop.metrics.attitude_error`).
    """

    trajectory: Trajectory
    result: RunResult
    error_deg: FloatArray | None
    error: AttitudeError | None = None


@dataclass(frozen=True)
class PipelineResult:
    """Everything one command computed.

    ``stream`` is the repaired stream the runs were integrated over: with
    ``align="initial"`` it starts at the first sample the reference covers.
    ``reference_wxyz`` is the reference at its samples (NaN where it has none).
    """

    stream: GyroStream
    runs: tuple[RunOutput, ...]
    reference: OrientationSeries | None
    reference_wxyz: FloatArray | None
    bias_rad_s: FloatArray
    report: Report


# A reference this many times sparser than the gyro is compared at its own rows only.
SPARSE_REFERENCE_FACTOR = 4.0


def associate(
    reference: OrientationSeries,
    t_ns: NDArray[np.int64],
    time_offset_ns: int = 0,
    max_gap_ns: int | None = None,
) -> FloatArray:
    """The reference slerped at ``t_ns`` ``(N,)``; rows it does not cover are NaN ``(N, 4)``.

    Args:
        reference: the orientation series.
        t_ns: ``(N,)`` times to evaluate it at.
        time_offset_ns: added to the reference's stamps before interpolation.
        max_gap_ns: times inside an interval between two reference rows longer
            than this are not covered (NaN) unless they fall on a row; ``None``
            slerps across any interval.
    """
    off = _check_offset(time_offset_ns)
    lo_ns, hi_ns = int(reference.t_ns[0]) + off, int(reference.t_ns[-1]) + off
    if lo_ns < _INT64.min or hi_ns > _INT64.max:
        raise ConfigError(
            f"{reference.source}: a time offset of {off} ns moves the reference stamps {reference.t_ns[0]}.."
            f"{reference.t_ns[-1]} outside the int64 nanosecond range"
        )
    t_ref = reference.t_ns + np.int64(off)
    out = np.full((t_ns.size, 4), np.nan)
    inside = (t_ns >= t_ref[0]) & (t_ns <= t_ref[-1])
    if not np.any(inside):
        return out
    tq = t_ns[inside]
    hi = np.clip(np.searchsorted(t_ref, tq, side="left"), 1, max(t_ref.size - 1, 1))
    if t_ref.size == 1:
        out[inside] = reference.quat_wxyz[0]
        return out
    lo = hi - 1
    # Fractions from integer differences: exact at every sample, no float epoch.
    u = (tq - t_ref[lo]).astype(np.float64) / (t_ref[hi] - t_ref[lo]).astype(np.float64)
    values = so3.quat_slerp(reference.quat_wxyz[lo], reference.quat_wxyz[hi], u)
    if max_gap_ns is not None:
        hole = ((t_ref[hi] - t_ref[lo]) > max_gap_ns) & (tq != t_ref[lo]) & (tq != t_ref[hi])
        values[hole] = np.nan
    out[inside] = values
    return out


def reference_gap_ns(reference: OrientationSeries, factor: float = REFERENCE_GAP_FACTOR) -> int | None:
    """The interval between reference rows beyond which :func:`associate` does not slerp.

    ``factor`` × the median spacing of the rows; ``None`` for fewer than 3 rows.
    """
    if len(reference) < 3:
        return None
    return int(factor * float(np.median(np.diff(reference.t_ns))))


def _align_mode(align: str, initial: str | ArrayLike, has_reference: bool) -> str:
    """``initial`` or ``none``, from ``--align`` and ``--initial`` (contradictions are errors)."""
    mode = str(align).strip().lower()
    if mode not in ALIGN_MODES:
        raise ConfigError(f"--align {align!r}: expected initial or none")
    name = initial.strip().lower() if isinstance(initial, str) else None
    explicit = name not in ("auto", "reference")
    if mode == "none":
        if name == "reference":
            raise ConfigError("--initial reference contradicts --align none; drop one of them")
        return "none"
    if mode == "initial" and explicit and has_reference:
        raise ConfigError(
            f"--initial {initial if name else 'quaternion'} contradicts --align initial (start from the reference); "
            "pass --align none to start from it"
        )
    return "initial" if has_reference and not explicit else "none"


def _bias(
    bias: str | ArrayLike,
    *,
    repaired: GyroStream,
    work: GyroStream,
    reference_wxyz: FloatArray | None,
    q0: FloatArray,
    omega_frame: str,
    parts: Sequence[slice],
) -> BiasInfo:
    choice = parse_bias(bias)
    if isinstance(choice, str):
        if choice == "none":
            return BiasInfo(mode="none")
        if choice == "static":
            # Rest before the reference starts counts too: the whole stream is searched.
            return static_bias(repaired)
        if reference_wxyz is None:
            raise ConfigError("--bias fit: expected a reference to fit against (--reference), found none")
        return fit_bias(work, reference_wxyz, initial_wxyz=q0, omega_frame=omega_frame, parts=parts)
    return given_bias(choice)


def reference_stamp_samples(
    reference: OrientationSeries, t_ns: NDArray[np.int64], time_offset_ns: int = 0
) -> NDArray[np.bool_] | None:
    """For a sparse reference, the gyro samples drift is measured at; ``None`` for a dense one.

    A reference whose median row spacing is more than :data:`SPARSE_REFERENCE_FACTOR`
    × the gyro's median interval is slerped across spans in which the true motion
    is not a great-circle arc, so the slerped values between its rows are not the
    truth and would show as error of an exact integration. Drift is then measured
    only at the gyro sample nearest each reference row, when it lies within half a
    gyro interval of the row (there the slerp spans at most that half interval).

    Args:
        reference: its stamps ``t_ns`` (before ``time_offset_ns``).
        t_ns: ``(N,)`` strictly increasing gyro times.
        time_offset_ns: added to the reference's stamps.

    Returns:
        ``(N,)`` mask, or ``None`` when the reference is dense or has fewer than 2 rows.
    """
    if len(reference) < 2 or t_ns.size < 2:
        return None
    gyro_dt = float(np.median(np.diff(t_ns)))
    ref_dt = float(np.median(np.diff(reference.t_ns)))
    if not ref_dt > SPARSE_REFERENCE_FACTOR * gyro_dt:
        return None
    t_ref = reference.t_ns + np.int64(time_offset_ns)
    t_ref = t_ref[(t_ref >= t_ns[0]) & (t_ref <= t_ns[-1])]
    hi = np.clip(np.searchsorted(t_ns, t_ref), 1, t_ns.size - 1)
    nearest = np.where(t_ns[hi] - t_ref < t_ref - t_ns[hi - 1], hi, hi - 1)
    close = np.abs(t_ns[nearest] - t_ref).astype(np.float64) <= 0.5 * gyro_dt
    mask = np.zeros(t_ns.size, dtype=np.bool_)
    mask[nearest[close]] = True
    return mask


def _associate(ref: OrientationSeries, repaired: GyroStream, time_offset_ns: int) -> tuple[FloatArray, ReferenceInfo]:
    """The reference at every sample of the stream, and the report's ``reference`` block."""
    time_offset_ns = _check_offset(time_offset_ns)
    gap_ns = reference_gap_ns(ref)
    full_ref = associate(ref, repaired.t_ns, time_offset_ns, gap_ns)
    covered = np.isfinite(full_ref[:, 0])
    t_ref0, t_ref1 = int(ref.t_ns[0]) + time_offset_ns, int(ref.t_ns[-1]) + time_offset_ns
    if not np.any(covered):
        shift = f" (shifted by {time_offset_ns} ns)" if time_offset_ns else ""
        raise ReferenceDataError(
            f"{ref.source}: expected a reference overlapping the gyro log; reference spans "
            f"{t_ref0}..{t_ref1} ns{shift}, gyro log {repaired.source} spans "
            f"{repaired.t_ns[0]}..{repaired.t_ns[-1]} ns"
        )
    in_span = (repaired.t_ns >= t_ref0) & (repaired.t_ns <= t_ref1)
    at_stamps = reference_stamp_samples(ref, repaired.t_ns, time_offset_ns)
    info = ReferenceInfo(
        source=ref.source,
        samples=len(ref),
        skipped_nonfinite=ref.skipped_nonfinite,
        outside_span=int(np.count_nonzero(~in_span)),
        extra={
            "inside_gaps": int(np.count_nonzero(in_span & ~covered)),
            "associated": int(np.count_nonzero(covered)),
            "max_gap_ns": gap_ns,
            "time_offset_ns": int(time_offset_ns),
            "dropped_duplicates": ref.dropped_duplicates,
            "unsorted": ref.unsorted,
            "drift_at": "gyro_samples" if at_stamps is None else "reference_stamps",
            "drift_samples": int(np.count_nonzero(covered if at_stamps is None else at_stamps & covered)),
            "spacing_ratio": float(np.median(np.diff(ref.t_ns))) / max(float(np.median(np.diff(repaired.t_ns))), 1.0)
            if len(ref) > 1
            else None,
        },
    )
    return full_ref, info


def resolve_reference(reference: OrientationSeries | str | Path | None, stream: GyroStream) -> OrientationSeries | None:
    """``reference`` as a series: a path or topic is loaded, ``None`` is the stream's own valid orientation.

    A string or path goes through :func:`imuprop.reference.load_reference` with
    the stream's log (``stream.source``) for topic references, read with the
    stream's own time source.
    """
    if reference is None:
        return stream.reference
    if isinstance(reference, OrientationSeries):
        return reference
    if not isinstance(reference, (str, Path)):
        raise ConfigError(
            f"reference: expected an OrientationSeries, a file or a topic of {stream.source}, "
            f"found {type(reference).__name__}"
        )
    from imuprop.reference import load_reference

    topic_options = {"time_source": stream.time_source} if stream.time_source in ("header", "log") else None
    return load_reference(reference, log=stream.source, stream=stream, topic_options=topic_options)


def _timing_policy(policy: TimingPolicy | Mapping[str, Any] | None) -> TimingPolicy:
    if policy is None:
        return TimingPolicy()
    if isinstance(policy, TimingPolicy):
        return policy
    names = {f.name for f in dataclasses.fields(TimingPolicy)}
    unknown = sorted(set(policy) - names)
    if unknown:
        raise ConfigError(f"policy: unknown field(s) {', '.join(unknown)}; expected {', '.join(sorted(names))}")
    return TimingPolicy(**policy)


def run(
    stream: GyroStream,
    *,
    runs: Sequence[RunSpec | str] | str = (DEFAULT_RUN,),
    reference: OrientationSeries | str | Path | None = None,
    bias: str | ArrayLike = "none",
    initial: str | ArrayLike = "auto",
    align: str = "auto",
    omega_frame: str = "body",
    renormalize: str = "every",
    gimbal_margin_deg: float = 1.0,
    time_offset_ns: int = 0,
    policy: TimingPolicy | Mapping[str, Any] | None = None,
) -> PipelineResult:
    """Repair the stream, associate the reference, estimate the bias, integrate every run, measure drift.

    Args:
        stream: as read.
        runs: run specs or ``method[/solver[/omega]]`` strings, or ``--runs``
            text (:func:`parse_runs`).
        reference: orientation to measure drift against: a series, a file
            or a topic of the stream's log (:func:`resolve_reference`);
            defaults to the stream's own valid reference.
        bias: ``none``, ``static`` (mean over still intervals), ``fit`` (fitted
            to the reference, :func:`imuprop.bias.fit_bias`), ``"X,Y,Z"`` or a
            ``(3,)`` bias in rad/s, subtracted from ω.
        initial: ``auto`` (the reference where there is one, else identity),
            ``identity``, ``reference``, ``"ROLL,PITCH,YAW"`` in degrees or a
            wxyz quaternion.
        align: ``initial`` (start at the first sample the reference covers, from
            its orientation there), ``none`` (the whole stream from
            ``initial``) or ``auto`` (``initial`` when there is a reference and
            ``initial`` is ``auto``/``reference``).
        omega_frame: ``body`` or ``world``.
        renormalize: ``every``, ``never`` or an interval N.
        gimbal_margin_deg: Euler singularity margin.
        time_offset_ns: added to the reference's stamps: a reference stamped
            0.25 s after the gyro for the same instant needs ``-250_000_000``
            (:func:`parse_time_offset_ns` reads it from seconds text).
        policy: timing repair policy, or its fields by name
            (``{"on_gap": "split", "gap_factor": 3}``).

    Raises:
        ReferenceDataError: the reference does not overlap the stream.
        ConfigError: contradicting or unknown options.
    """
    specs = (
        list(parse_runs(runs))
        if isinstance(runs, str)
        else [RunSpec.parse(r) if isinstance(r, str) else r for r in runs]
    )
    if not specs:
        raise ConfigError("expected at least one run")
    pol = _timing_policy(policy)
    loaded = resolve_reference(reference, stream)
    repaired, events = repair(stream, pol)
    summary = summarize(stream, events)
    # The report says by which rules the stream was repaired, beside what the repairs touched.
    summary = dataclasses.replace(summary, extra={**summary.extra, "policy": dataclasses.asdict(pol)})
    ref = loaded if reference is not None else repaired.reference
    mode = _align_mode(align, initial, ref is not None)

    full_ref, ref_info = _associate(ref, repaired, time_offset_ns) if ref is not None else (None, None)
    if mode == "initial":
        assert full_ref is not None
        k0 = int(np.argmax(np.isfinite(full_ref[:, 0])))
        work = take(repaired, slice(k0, None)) if k0 else repaired
        ref_wxyz: FloatArray | None = full_ref[k0:]
        q0 = so3.quat_normalize(full_ref[k0])
    else:
        k0 = 0
        work, ref_wxyz = repaired, full_ref
        q0 = parse_initial(initial)
    if len(work) < 2:
        raise ReferenceDataError(
            f"{stream.source}: expected at least 2 gyro samples from the first one the reference covers, "
            f"found {len(work)}"
        )

    stamps = _drift_samples(ref, ref_wxyz, repaired.t_ns, time_offset_ns, k0=k0, aligned=mode == "initial")

    # --on-gap split: each segment between gaps is integrated on its own (timing.integrate_segments).
    parts = segments(work, events) if pol.on_gap == "split" else [slice(0, len(work))]
    bias_info = _bias(
        bias, repaired=repaired, work=work, reference_wxyz=ref_wxyz, q0=q0, omega_frame=omega_frame, parts=parts
    )
    bias_vec = np.array(bias_info.rad_s, dtype=np.float64)
    trajectories = [
        integrate_segments(
            work,
            parts,
            integrate,
            q0,
            ref_wxyz,
            method=s.method,
            solver=s.solver,
            omega=s.omega,
            omega_frame=omega_frame,
            bias=bias_vec,
            renormalize=renormalize,
            gimbal_margin_deg=gimbal_margin_deg,
        )
        for s in specs
    ]
    for traj in trajectories:
        _check_finite(traj, work, bias_vec)
    trajectories = _with_departures(trajectories)

    yard_q: FloatArray | None = ref_wxyz
    against: str | None = "reference" if ref_wxyz is not None else None
    yard_index: int | None = None
    if ref_wxyz is None and len(trajectories) > 1:
        yard_index = most_accurate(trajectories)
        yard_q = trajectories[yard_index].quat_wxyz
        against = f"run:{trajectories[yard_index].label}"

    outputs = []
    for i, traj in enumerate(trajectories):
        err = attitude_error(traj.quat_wxyz, yard_q) if yard_q is not None and against is not None else None
        measured = err if err is None or stamps is None or ref_wxyz is None else _at(err, stamps)
        numerical = numerical_drift(traj)
        result = RunResult(
            method=traj.method,
            solver=traj.solver,
            omega=traj.omega_model,
            samples_per_s=traj.samples_per_s,
            final_quat_wxyz=tuple(float(v) for v in traj.quat_wxyz[-1]),  # type: ignore[arg-type]
            drift=drift(measured, traj.t_ns, against) if measured is not None and against is not None else None,
            max_norm_error=numerical["max_norm_error"],
            max_orthogonality_error=numerical["max_orthogonality_error"],
            events=traj.events,
            extra={"yardstick": True} if i == yard_index else {},
        )
        outputs.append(RunOutput(traj, result, None if err is None else np.degrees(err.total_rad), err))

    all_events: list[Event] = [*stream.events, *events, *(ref.events if ref is not None else ())]
    for traj in trajectories:
        all_events.extend(traj.events)
    extra: dict[str, Any] = {
        "alignment": {
            "mode": mode,
            "t_ns": int(work.t_ns[0]),
            "quat_wxyz": [float(v) for v in q0],
            "excluded_before": k0,
        },
        "drift_against": against,
    }
    if yard_index is not None:
        extra["drift_note"] = (
            f"no reference: every run is compared against the most accurate one, {trajectories[yard_index].label} "
            "(highest-order ω model and solver); these figures are differences between methods, not errors"
        )
    report = Report(
        input=InputInfo(stream.source, stream.format, stream.topic, stream.time_source),
        stream=summary,
        bias=bias_info,
        reference=ref_info,
        runs=tuple(o.result for o in outputs),
        events=tuple(all_events),
        extra=extra,
    )
    return PipelineResult(work, tuple(outputs), ref, ref_wxyz, bias_vec, report)


MIN_COMPARED = 2


def _drift_samples(
    ref: OrientationSeries | None,
    ref_wxyz: FloatArray | None,
    t_ns: NDArray[np.int64],
    time_offset_ns: int,
    *,
    k0: int,
    aligned: bool,
) -> NDArray[np.bool_] | None:
    """The work stream's samples drift is measured at when the reference is sparse (else ``None``).

    Raises:
        ReferenceDataError: drift could be measured at fewer than 2 samples besides the alignment one.
    """
    if ref is None or ref_wxyz is None:
        return None
    full = reference_stamp_samples(ref, t_ns, time_offset_ns)
    stamps = None if full is None else full[k0:]
    rows = np.isfinite(ref_wxyz[:, 0])
    if stamps is not None:
        rows &= stamps
    if aligned:
        rows[0] = False  # the run starts from the reference there: its error is 0 by construction
    if np.count_nonzero(rows) < MIN_COMPARED:
        raise ReferenceDataError(
            f"{ref.source}: expected the reference at {MIN_COMPARED} or more gyro samples besides the alignment one, "
            f"found {int(np.count_nonzero(rows))}; a drift measured there would say nothing"
        )
    return stamps


def _at(err: AttitudeError, mask: NDArray[np.bool_]) -> AttitudeError:
    """``err`` with the samples outside ``mask`` set to NaN (not counted by :func:`drift`)."""
    return AttitudeError(*(np.where(mask, a, np.nan) for a in (err.total_rad, err.tilt_rad, err.heading_rad)))


def _check_finite(traj: Trajectory, work: GyroStream, bias_vec: FloatArray) -> None:
    """Raise InputError when the run's orientation is not finite: NaN must never read as a small drift."""
    bad = np.flatnonzero(~np.all(np.isfinite(traj.quat_wxyz), axis=1))
    if bad.size == 0:
        return
    k = int(bad[0])
    i = min(int(np.searchsorted(work.t_ns, traj.t_ns[k])), len(work) - 1)
    with np.errstate(over="ignore", invalid="ignore"):
        rate = float(np.linalg.norm(work.omega_b[max(i - 1, 0)] - bias_vec))
    raise InputError(
        f"{work.source}: run {traj.label} became non-finite at t_ns={int(traj.t_ns[k])} (sample {i}, |omega - bias| "
        f"= {rate:.6g} rad/s); expected rates and bias a gyro can measure"
    )


def _with_departures(trajectories: list[Trajectory]) -> list[Trajectory]:
    """Euler runs with each gimbal-lock event measured against the most accurate other run."""
    others = [t for t in trajectories if t.method != Method.EULER.value]
    if not others:
        return trajectories
    baseline = others[most_accurate(others)]
    return [
        dataclasses.replace(t, events=gimbal_departures(t, baseline)) if t.method == Method.EULER.value else t
        for t in trajectories
    ]


def compare(stream: GyroStream, **options: Any) -> Report:
    """:func:`run` over :data:`DEFAULT_RUNS` (unless ``runs`` is given) and return only the report.

    Options take the command line's words as well as objects:
    ``reference="gt.csv"`` or a topic, ``bias="static"`` or ``"0.1,0,0"``,
    ``initial="10,0,0"``, ``runs="quat,euler/rk4/linear"``, ``policy={"on_gap": "split"}``.
    """
    options.setdefault("runs", DEFAULT_RUNS)
    return run(stream, **options).report


__all__ = [
    "ALIGN_MODES",
    "DEFAULT_RUN",
    "DEFAULT_RUNS",
    "REFERENCE_GAP_FACTOR",
    "PipelineResult",
    "RunOutput",
    "RunSpec",
    "associate",
    "compare",
    "default_omega",
    "parse_initial",
    "parse_runs",
    "parse_time_offset_ns",
    "reference_gap_ns",
    "resolve_reference",
    "run",
]
