"""The whole flow, as plain functions: stream → timing → bias → runs → drift → report.

:func:`run` is what ``imuprop integrate``, ``compare`` and ``view`` call; it
returns the trajectories and per-sample errors beside the :class:`Report`, so
that writers (files, Rerun) need not compute anything again.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import so3
from imuprop.errors import ConfigError, ReferenceDataError
from imuprop.integrate import integrate
from imuprop.model import (
    BiasInfo,
    Drift,
    Event,
    GyroStream,
    InputInfo,
    OrientationSeries,
    ReferenceInfo,
    Report,
    RunResult,
    Trajectory,
)
from imuprop.timing import TimingPolicy, integrate_segments, repair, segments, summarize

FloatArray = NDArray[np.float64]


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
        """Parse ``method/solver/omega`` (e.g. ``quat/exp/cubic``)."""
        parts = text.strip().split("/")
        if len(parts) != 3 or not all(parts):
            raise ConfigError(f"run {text!r}: expected METHOD/SOLVER/OMEGA such as quat/exp/cubic")
        return cls(*parts)


@dataclass(frozen=True)
class RunOutput:
    """A run's trajectory, its summary and its per-sample error in degrees.

    ``error_deg`` is ``(N,)`` against what ``result.drift.against`` names, NaN
    where that yardstick has no value (outside the reference's span).
    """

    trajectory: Trajectory
    result: RunResult
    error_deg: FloatArray | None


@dataclass(frozen=True)
class PipelineResult:
    """Everything one command computed."""

    stream: GyroStream
    runs: tuple[RunOutput, ...]
    reference: OrientationSeries | None
    reference_wxyz: FloatArray | None
    bias_rad_s: FloatArray
    report: Report


def associate(reference: OrientationSeries, t_ns: NDArray[np.int64], time_offset_ns: int = 0) -> FloatArray:
    """The reference slerped at ``t_ns`` ``(N,)``; rows outside its span are NaN ``(N, 4)``.

    ``time_offset_ns`` is added to the reference's stamps before interpolation.
    """
    t_ref = reference.t_ns + np.int64(time_offset_ns)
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
    out[inside] = so3.quat_slerp(reference.quat_wxyz[lo], reference.quat_wxyz[hi], u)
    return out


def _drift(error_rad: FloatArray, t_ns: NDArray[np.int64], against: str) -> Drift:
    ok = np.isfinite(error_rad)
    if not np.any(ok):
        raise ReferenceDataError(f"drift against {against}: no sample overlaps")
    e_deg = np.degrees(error_rad[ok])
    t = t_ns[ok]
    minutes = float(t[-1] - t[0]) / 60e9
    return Drift(
        against=against,
        final_deg=float(e_deg[-1]),
        max_deg=float(e_deg.max()),
        rms_deg=float(np.sqrt(np.mean(e_deg**2))),
        rate_deg_per_min=float(e_deg[-1] / minutes) if minutes > 0 else float("nan"),
    )


def _initial(initial: str | ArrayLike, reference_wxyz: FloatArray | None) -> FloatArray:
    if isinstance(initial, str):
        if initial == "identity" or (initial == "auto" and reference_wxyz is None):
            return np.array([1.0, 0.0, 0.0, 0.0])
        if initial in ("reference", "auto"):
            if reference_wxyz is None or not np.any(np.isfinite(reference_wxyz[:, 0])):
                raise ConfigError("--initial reference: expected a reference overlapping the log, found none")
            return reference_wxyz[int(np.argmax(np.isfinite(reference_wxyz[:, 0])))]
        try:
            return so3.euler_zyx_to_quat(so3.parse_rpy_deg(initial))
        except ValueError as exc:
            raise ConfigError(f"--initial: {exc} (or identity|reference)") from None
    q = np.asarray(initial, dtype=np.float64)
    if q.shape != (4,):
        raise ConfigError(f"initial orientation: expected a (w, x, y, z) quaternion, found shape {q.shape}")
    return so3.quat_normalize(q)


def run(
    stream: GyroStream,
    *,
    runs: Sequence[RunSpec | str] = ("quat/exp/linear",),
    reference: OrientationSeries | None = None,
    bias: str | ArrayLike = "none",
    initial: str | ArrayLike = "auto",
    omega_frame: str = "body",
    renormalize: str = "every",
    gimbal_margin_deg: float = 1.0,
    time_offset_ns: int = 0,
    policy: TimingPolicy | None = None,
) -> PipelineResult:
    """Repair the stream, subtract the bias, integrate every run and measure drift.

    Args:
        stream: as read.
        runs: run specs or ``method/solver/omega`` strings.
        reference: orientation to measure drift against; defaults to the
            stream's own valid reference.
        bias: ``none`` or a rad/s ``(3,)`` bias subtracted from ω.
        initial: ``auto`` (the reference's first overlapping sample, else
            identity), ``identity``, ``reference``, ``"ROLL,PITCH,YAW"`` in degrees
            or a wxyz quaternion.
        omega_frame: ``body`` or ``world``.
        renormalize: ``every``, ``never`` or an interval N.
        gimbal_margin_deg: Euler singularity margin.
        time_offset_ns: added to the reference's stamps.
        policy: timing repair policy.
    """
    specs = [RunSpec.parse(r) if isinstance(r, str) else r for r in runs]
    if not specs:
        raise ConfigError("expected at least one run")
    repaired, events = repair(stream, policy or TimingPolicy())
    summary = summarize(stream, events)
    if isinstance(bias, str):
        if bias != "none":
            raise ConfigError(f"--bias {bias}: not available yet; expected none or X,Y,Z in rad/s")
        bias_vec = np.zeros(3)
    else:
        bias_vec = np.asarray(bias, dtype=np.float64).reshape(3)
    ref = reference if reference is not None else repaired.reference
    ref_wxyz = associate(ref, repaired.t_ns, time_offset_ns) if ref is not None else None
    if ref is not None and ref_wxyz is not None and not np.any(np.isfinite(ref_wxyz[:, 0])):
        raise ReferenceDataError(
            f"{ref.source}: reference spans {ref.t_ns[0]}..{ref.t_ns[-1]} ns, "
            f"gyro log spans {repaired.t_ns[0]}..{repaired.t_ns[-1]} ns: no overlap"
        )
    q0 = _initial(initial, ref_wxyz)
    # --on-gap split: each segment between gaps is integrated on its own (timing.integrate_segments).
    parts = segments(repaired, events) if (policy or TimingPolicy()).on_gap == "split" else [slice(0, len(repaired))]
    trajectories = [
        integrate_segments(
            repaired,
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
    outputs = []
    for traj in trajectories:
        if ref_wxyz is not None:
            err = so3.geodesic_angle(traj.quat_wxyz, ref_wxyz)
            drift: Drift | None = _drift(err, traj.t_ns, "reference")
        elif len(trajectories) > 1:
            yard = trajectories[0]
            err = so3.geodesic_angle(traj.quat_wxyz, yard.quat_wxyz)
            drift = _drift(err, traj.t_ns, f"run:{yard.label}")
        else:
            err, drift = None, None
        result = RunResult(
            method=traj.method,
            solver=traj.solver,
            omega=traj.omega_model,
            samples_per_s=traj.samples_per_s,
            final_quat_wxyz=tuple(float(v) for v in traj.quat_wxyz[-1]),  # type: ignore[arg-type]
            drift=drift,
            max_norm_error=None if traj.norm_error is None else float(np.max(np.abs(traj.norm_error))),
            max_orthogonality_error=(
                None if traj.orthogonality_error is None else float(np.max(traj.orthogonality_error))
            ),
            events=traj.events,
        )
        outputs.append(RunOutput(traj, result, None if err is None else np.degrees(err)))
    ref_info = None
    if ref is not None and ref_wxyz is not None:
        ref_info = ReferenceInfo(
            source=ref.source,
            samples=len(ref),
            skipped_nonfinite=ref.skipped_nonfinite,
            outside_span=int(np.count_nonzero(~np.isfinite(ref_wxyz[:, 0]))),
        )
    all_events: list[Event] = [*stream.events, *events]
    for traj in trajectories:
        all_events.extend(traj.events)
    report = Report(
        input=InputInfo(stream.source, stream.format, stream.topic, stream.time_source),
        stream=summary,
        bias=BiasInfo(mode="none" if isinstance(bias, str) else "given", rad_s=tuple(bias_vec)),  # type: ignore[arg-type]
        reference=ref_info,
        runs=tuple(o.result for o in outputs),
        events=tuple(all_events),
    )
    return PipelineResult(repaired, tuple(outputs), ref, ref_wxyz, bias_vec, report)


def compare(stream: GyroStream, **options: object) -> Report:
    """:func:`run` and return only the report."""
    return run(stream, **options).report  # type: ignore[arg-type]
