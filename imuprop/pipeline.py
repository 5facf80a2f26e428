"""The whole flow as a short sequence of typed stages.

:func:`run` is what ``imuprop integrate``, ``compare`` and ``view`` call:

1. :func:`imuprop.quality.prepare` checks and repairs the stream (``Prepared``);
2. :func:`imuprop.reference.align` associates the reference and chooses where
   the runs start (``Alignment``);
3. :func:`imuprop.bias.estimate` finds the bias (``BiasInfo``);
4. :func:`imuprop.segments.integrate_run` integrates each run (``Trajectory``);
5. :func:`imuprop.metrics.score` measures drift (``Scoring``);
6. :func:`imuprop.report.build` gathers the report (``Report``).

A new stage is one more call here and one more field in :class:`PipelineResult`
or the report. The result holds the trajectories and per-sample errors beside
the report, so that writers (files, Rerun) need not compute anything again.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import bias as bias_stage
from imuprop import metrics, quality, report, segments
from imuprop import reference as association
from imuprop.metrics import RunOutput
from imuprop.model import GyroStream, OrientationSeries, Report
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_RENORMALIZE,
    DEFAULT_RUN,
    DEFAULT_RUNS,
    AlignMode,
    OmegaFrame,
    RunSpec,
    TimingPolicy,
    for_increments,
    run_specs,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PipelineResult:
    """Everything one command computed.

    ``stream`` is the repaired stream the runs were integrated over: with
    ``align="initial"`` it starts at the first sample the reference covers.
    ``reference_wxyz`` is the reference at its samples (NaN where it has none);
    ``drift_mask`` the samples drift is measured at for a sparse reference
    (``None``: wherever the reference has a value).
    """

    stream: GyroStream
    runs: tuple[RunOutput, ...]
    reference: OrientationSeries | None
    reference_wxyz: FloatArray | None
    bias_rad_s: FloatArray
    report: Report
    drift_mask: NDArray[np.bool_] | None = None


def run(
    stream: GyroStream,
    *,
    runs: RunSpec | str | Sequence[RunSpec | str] = (DEFAULT_RUN,),
    reference: OrientationSeries | str | Path | None = None,
    bias: str | ArrayLike = "none",
    initial: str | ArrayLike = "auto",
    align: str = AlignMode.AUTO,
    omega_frame: str = OmegaFrame.BODY,
    renormalize: str | int = DEFAULT_RENORMALIZE,
    gimbal_margin_deg: float = DEFAULT_GIMBAL_MARGIN_DEG,
    time_offset_ns: int = 0,
    policy: TimingPolicy | Mapping[str, Any] | None = None,
) -> PipelineResult:
    """Repair the stream, associate the reference, estimate the bias, integrate every run, measure drift.

    Args:
        stream: as read.
        runs: run specs or ``method[/solver[/omega]]`` strings, or runs-list
            text (:func:`imuprop.options.parse_runs`).
        reference: orientation to measure drift against: a series, a file
            or a topic of the stream's log (:func:`imuprop.reference.resolve_reference`);
            defaults to the stream's own valid reference.
        bias: ``none``, ``static`` (mean over still intervals), ``fit`` (fitted
            to the reference, :func:`imuprop.bias.fit_bias`), ``"X,Y,Z"`` or a
            ``(3,)`` bias in rad/s, subtracted from ω.
        initial: ``auto`` (the reference where there is one, else identity),
            ``identity``, ``reference``, ``"ROLL,PITCH,YAW"`` in degrees or a
            wxyz quaternion.
        align: ``initial``, ``none`` or ``auto`` (:func:`imuprop.reference.align`).
        omega_frame: ``body`` or ``world``.
        renormalize: ``every``, ``never`` or an interval N.
        gimbal_margin_deg: Euler singularity margin.
        time_offset_ns: added to the reference's stamps: a reference stamped
            0.25 s after the gyro for the same instant needs ``-250_000_000``
            (:func:`imuprop.options.parse_time_offset_ns` reads it from seconds text).
        policy: timing repair policy, or its fields by name
            (``{"on_gap": "split", "gap_factor": 3}``).

    Raises:
        ReferenceDataError: the reference does not overlap the stream.
        ConfigError: contradicting or unknown options.
    """
    specs = run_specs(runs)
    if stream.dtheta_b is not None:
        specs = for_increments(specs)
    pol = policy if isinstance(policy, TimingPolicy) else TimingPolicy.from_options(dict(policy or {}))
    loaded = association.resolve_reference(reference, stream)  # before any work: a bad path fails fast
    prepared = quality.prepare(stream, pol)
    ref = loaded if reference is not None else prepared.stream.reference
    alignment = association.align(prepared.stream, ref, align=align, initial=initial, time_offset_ns=time_offset_ns)
    parts = segments.split_points(alignment.work, prepared.events, pol)
    bias_info = bias_stage.estimate(
        bias, repaired=prepared.stream, alignment=alignment, omega_frame=omega_frame, parts=parts
    )
    bias_rad_s = np.array(bias_info.rad_s, dtype=np.float64)
    trajectories = [
        segments.integrate_run(
            alignment.work,
            parts,
            alignment.q0_wxyz,
            alignment.reference_wxyz,
            spec,
            omega_frame=omega_frame,
            bias_rad_s=bias_rad_s,
            renormalize=renormalize,
            gimbal_margin_deg=gimbal_margin_deg,
        )
        for spec in specs
    ]
    scoring = metrics.score(trajectories, alignment.reference_wxyz, alignment.drift_mask)
    built = report.build(stream, prepared, alignment, bias_info, scoring)
    return PipelineResult(
        alignment.work, scoring.runs, ref, alignment.reference_wxyz, bias_rad_s, built, alignment.drift_mask
    )


def compare(stream: GyroStream, **options: Any) -> Report:
    """:func:`run` over :data:`imuprop.options.DEFAULT_RUNS` (unless ``runs`` is given); only the report."""
    options.setdefault("runs", DEFAULT_RUNS)
    return run(stream, **options).report


__all__ = ["PipelineResult", "RunOutput", "compare", "run"]
