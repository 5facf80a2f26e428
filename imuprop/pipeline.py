"""The whole flow as a short sequence of typed stages.

:func:`run` is what ``imuprop integrate``, ``compare`` and ``view`` call:

1. :func:`imuprop.quality.prepare` checks and repairs the stream (``Prepared``);
2. :func:`imuprop.reference.align` associates the reference and chooses where
   the runs start (``Alignment``);
3. :func:`imuprop.bias.estimate` finds the bias (``BiasInfo``);
4. :func:`imuprop.segments.integrate_run` integrates each run (``Trajectory``);
5. :func:`imuprop.metrics.score` measures drift (``Scoring``);
6. :func:`imuprop.report.build` gathers the report (``Report``).

Where asked, :mod:`imuprop.calibrate` estimates the reference's clock offset
(before association) and body frame, and fits a calibration model jointly with
them (after it, associating again at the estimates); :mod:`imuprop.envelope`
sets the drift against what the gyro's noise predicts.

A new stage is one more call here and one more field in :class:`PipelineResult`
or the report. The result holds the trajectories and per-sample errors beside
the report, so that writers (files, Rerun) need not compute anything again.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuprop import bias as bias_stage
from imuprop import calibrate, integration, metrics, quality, report, segments
from imuprop import envelope as noise_envelope
from imuprop import reference as association
from imuprop.errors import ConfigError
from imuprop.metrics import RunOutput
from imuprop.model import (
    BiasInfo,
    CalibrationInfo,
    FrameRotationInfo,
    GyroStream,
    NoiseModel,
    OrientationSeries,
    Report,
    RunResult,
    TimeOffsetInfo,
)
from imuprop.options import (
    DEFAULT_GIMBAL_MARGIN_DEG,
    DEFAULT_MAX_TIME_OFFSET_S,
    DEFAULT_RENORMALIZE,
    DEFAULT_RUN,
    DEFAULT_RUNS,
    AlignMode,
    BiasMode,
    FitModel,
    OmegaFrame,
    RunSpec,
    TimingPolicy,
    check_number,
    check_time_offset_ns,
    choice,
    for_increments,
    parse_bias,
    parse_frame_rotation,
    run_specs,
)
from imuprop.ordered import threads
from imuprop.progress import Progress, Stopwatch, notice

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


@dataclass(frozen=True)
class Explanation:
    """What the offset, frame and calibration estimates found (each ``None`` when not asked for)."""

    alignment: association.Alignment
    parts: list[slice]
    bias: BiasInfo
    calibration: calibrate.Calibration | None = None
    info: CalibrationInfo | None = None


@dataclass(frozen=True)
class _Asked:
    """The estimates asked for, and the model to fit."""

    offset_ns: int
    offset_auto: bool
    max_offset_ns: int
    frame: str | FloatArray | None
    model: calibrate.ModelSpec
    omega_frame: str
    align: str
    initial: str | ArrayLike
    noise: NoiseModel | None = None


def _offset_and_frame(
    asked: _Asked, repaired: GyroStream, ref: OrientationSeries
) -> tuple[int, TimeOffsetInfo | None, FloatArray | None, FrameRotationInfo | None]:
    """The coarse time offset and the rate-pair frame rotation (or the given ones)."""
    offset, coarse = asked.offset_ns, None
    if asked.offset_auto:
        coarse = calibrate.coarse_time_offset(repaired, ref, max_offset_ns=asked.max_offset_ns)
        offset = coarse.coarse_ns
    if asked.frame is None:
        return offset, coarse, None, None
    if isinstance(asked.frame, str):
        q_bs, _, pairs = calibrate.rate_frame_rotation(repaired, ref, offset)
        rate_rpy = calibrate.frame_info("auto", q_bs).rpy_deg
        return offset, coarse, q_bs, calibrate.frame_info("auto", q_bs, rate_fit_rpy_deg=rate_rpy, rate_pairs=pairs)
    return offset, coarse, asked.frame, calibrate.frame_info("given", asked.frame)


def _aligned(
    asked: _Asked,
    repaired: GyroStream,
    ref: OrientationSeries | None,
    offset: int,
    q_bs: FloatArray | None,
    **blocks: Any,
) -> association.Alignment:
    """The align stage over the reference in the IMU frame, its report block carrying the estimates."""
    in_imu = ref if ref is None or q_bs is None else calibrate.rotate_reference(ref, q_bs)
    alignment = association.align(repaired, in_imu, align=asked.align, initial=asked.initial, time_offset_ns=offset)
    if alignment.info is None or not blocks:
        return alignment
    return replace(alignment, info=replace(alignment.info, **blocks))


def explain(  # noqa: PLR0917
    asked: _Asked,
    bias: str | ArrayLike,
    prepared: quality.Prepared,
    ref: OrientationSeries | None,
    pol: TimingPolicy,
    progress: bool = False,
) -> Explanation:
    """Offset, frame, alignment, bias and calibration model: the stages between quality and integration.

    ``progress`` draws a bar on a terminal while the bias or the calibration model is fitted.
    """
    fit_bias = parse_bias(bias) is BiasMode.FIT
    modelled = asked.model.fit is not FitModel.BIAS or asked.model.drift_s is not None
    if modelled and not fit_bias:
        if asked.model.drift_s is not None:
            raise ConfigError(
                f"bias_drift_s {asked.model.drift_s:g}: expected together with bias='fit'", param="bias_drift_s"
            )
        raise ConfigError(f"fit {asked.model.fit.value}: expected together with bias='fit'", param="fit")
    if ref is None and asked.offset_auto:
        raise ConfigError("time_offset 'auto': expected a reference to estimate it against", param="time_offset")
    if ref is None and asked.frame is not None:
        raise ConfigError("frame_rotation: expected a reference whose frame it rotates", param="frame_rotation")
    repaired = prepared.stream
    coarse, frame, q_bs, offset = None, None, None, asked.offset_ns
    if ref is not None:
        offset, coarse, q_bs, frame = _offset_and_frame(asked, repaired, ref)
    alignment = _aligned(asked, repaired, ref, offset, q_bs, time_offset=coarse, frame_rotation=frame)
    parts = segments.split_points(alignment.work, prepared.events, pol)
    refine_offset = coarse is not None and coarse.note is None
    joint = (fit_bias and modelled) or refine_offset or (frame is not None and frame.mode == "auto")
    if not joint or ref is None:
        bias_info = bias_stage.estimate(
            bias, repaired=repaired, alignment=alignment, omega_frame=asked.omega_frame, parts=parts, progress=progress
        )
        return Explanation(alignment, parts, bias_info)
    return _joint(
        asked,
        bias,
        prepared,
        ref,
        pol,
        alignment=alignment,
        parts=parts,
        coarse=coarse,
        frame=frame,
        q_bs=q_bs,
        offset=offset,
        refine_offset=refine_offset,
        progress=progress,
    )


def _joint(
    asked: _Asked,
    bias: str | ArrayLike,
    prepared: quality.Prepared,
    ref: OrientationSeries,
    pol: TimingPolicy,
    *,
    alignment: association.Alignment,
    parts: list[slice],
    coarse: TimeOffsetInfo | None,
    frame: FrameRotationInfo | None,
    q_bs: FloatArray | None,
    offset: int,
    refine_offset: bool,
    progress: bool,
) -> Explanation:
    """The joint fit of the model with the offset and frame, then the align stage again at its estimates.

    On a terminal one bar counts the Gauss–Newton iterations of every fit, this
    one and the models scored after it (:func:`imuprop.calibrate.fit_model`):
    its end is an upper bound, since a fit usually stops before its last one.
    """
    if asked.omega_frame != OmegaFrame.BODY:
        raise ConfigError("omega_frame 'world': the calibration fit models body-frame rates", param="omega_frame")
    if prepared.stream.dtheta_b is not None:
        raise ConfigError(  # about the log with these options: named by its path, not by one parameter
            f"{prepared.stream.source}: the calibration fit (fit='bias+scale', fit='full', bias_drift_s=S, "
            "time_offset='auto', frame_rotation='auto') models gyro rates; expected rates, found delta angles"
        )
    fit_bias = parse_bias(bias) is BiasMode.FIT
    model = asked.model
    if not fit_bias:
        fixed = bias_stage.estimate(bias, repaired=prepared.stream, alignment=alignment, parts=parts)
        model = calibrate.ModelSpec(FitModel.BIAS, None, fixed.rad_s)
    spec = bias_stage.fit_run(prepared.stream)  # rates: increments were refused above
    q0 = None if alignment.mode is AlignMode.INITIAL else alignment.q0_wxyz
    problem = calibrate.make_problem(
        alignment.work, parts, ref, offset_ns=offset, q_bs=q_bs, spec=spec, drift_mask=alignment.drift_mask, q0_wxyz=q0
    )
    rotate = frame is not None and frame.mode == "auto"
    candidates = calibrate.candidate_models(model) if fit_bias else []
    with Progress(calibrate.fit_steps(1 + len(candidates)), "fitting the calibration", enabled=progress) as bar:
        fitted = calibrate.fit_model(problem, model, offset=refine_offset, rotation=rotate, bar=bar)
        scored = replace(problem, offset_ns=fitted.calibration.offset_ns, q_bs=fitted.calibration.q_bs)
        scores = calibrate.score_models(scored, candidates, bar=bar)
    cal = fitted.calibration
    if coarse is not None and refine_offset:
        coarse = replace(coarse, refined=True, standard_error_ns=fitted.offset_se_ns)
    if frame is not None and rotate:
        frame = calibrate.frame_info(
            "auto",
            cal.q_bs,
            rate_fit_rpy_deg=frame.rate_fit_rpy_deg,
            rate_pairs=frame.rate_pairs,
            standard_error_deg=fitted.rotation_se_deg,
        )
    final_q = cal.q_bs if q_bs is not None else None
    alignment = _aligned(asked, prepared.stream, ref, cal.offset_ns, final_q, time_offset=coarse, frame_rotation=frame)
    parts = segments.split_points(alignment.work, prepared.events, pol)
    if not fit_bias:
        return Explanation(alignment, parts, fixed, cal)
    mean_bias = cal.bias_at(alignment.work.t_ns).mean(axis=0)
    bias_info = BiasInfo(
        mode="fit",
        rad_s=(float(mean_bias[0]), float(mean_bias[1]), float(mean_bias[2])),
        iterations=fitted.iterations,
        rms_deg=fitted.rms_deg,
        samples=fitted.samples,
        fit_run=spec.label,
    )
    return Explanation(alignment, parts, bias_info, cal, calibrate.calibration_info(fitted, scores))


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
    time_offset_ns: int | str = 0,
    policy: TimingPolicy | Mapping[str, Any] | None = None,
    max_time_offset_ns: int = round(DEFAULT_MAX_TIME_OFFSET_S * 1e9),
    frame_rotation: str | ArrayLike | None = None,
    fit: str = FitModel.BIAS,
    bias_drift_s: float | None = None,
    noise: NoiseModel | str | Path | None = None,
    progress: bool = False,
    stopwatch: Stopwatch | None = None,
    compile_ahead: bool = False,
    keep_samples: bool = True,
) -> PipelineResult:
    """Repair the stream, associate the reference, estimate the bias, integrate every run, measure drift.

    Args:
        stream: as read.
        runs: run specs or ``method[/solver[/omega]]`` strings, or runs-list text (:func:`imuprop.options.parse_runs`).
        reference: orientation to measure drift against: a series, a file or a topic of the stream's log
            (:func:`imuprop.reference.resolve_reference`); defaults to the stream's own valid reference.
        bias: ``none``, ``static`` (mean over still intervals), ``fit`` (fitted
            to the reference, :func:`imuprop.bias.fit_bias`), ``"X,Y,Z"`` or a
            ``(3,)`` bias in rad/s, subtracted from ω.
        initial: ``auto`` (the reference where there is one, else identity), ``identity``, ``reference``,
            ``"ROLL,PITCH,YAW"`` in degrees or a wxyz quaternion.
        align: ``initial``, ``none`` or ``auto`` (:func:`imuprop.reference.align`).
        omega_frame: ``body`` or ``world``.
        renormalize: ``every``, ``never`` or an interval N.
        gimbal_margin_deg: Euler singularity margin.
        time_offset_ns: added to the reference's stamps: a reference stamped
            0.25 s after the gyro for the same instant needs ``-250_000_000``
            (:func:`imuprop.options.parse_time_offset_ns` reads seconds); ``"auto"`` estimates it.
        policy: timing repair policy, or its fields by name (``{"on_gap": "split", "gap_factor": 3}``).
        frame_rotation: ``auto``, ``"ROLL,PITCH,YAW"`` degrees or a wxyz q_bs (reference body → IMU frame).
        max_time_offset_ns: ``auto`` searches ±this.
        fit: calibration model with ``bias="fit"``: ``bias``, ``bias+scale`` or ``full``.
        bias_drift_s: knot spacing of a piecewise-linear bias, s.
        noise: a noise model (or the JSON of ``imuprop noise``) for the drift envelope.
        progress: on a terminal, progress bars for the long stages and a line before compiling.
        stopwatch: times the stages into the report's ``timings_s``, after those timed on it already.
        compile_ahead: share the runs to compile with a second process (the command line's choice).
        keep_samples: keep every run's samples (``runs``), for the writers and the view; without, ``runs``
            is empty and the same report is made from a few runs held at a time (:func:`_scored_in_groups`).

    Raises:
        ReferenceDataError: the reference does not overlap the stream.
        ConfigError: contradicting or unknown options.
    """
    specs = for_increments(run_specs(runs)) if stream.dtheta_b is not None else run_specs(runs)
    pol = TimingPolicy.of(policy)
    asked = _asked(
        time_offset_ns=time_offset_ns,
        max_time_offset_ns=max_time_offset_ns,
        frame_rotation=frame_rotation,
        fit=fit,
        bias_drift_s=bias_drift_s,
        omega_frame=omega_frame,
        align=align,
        initial=initial,
        noise=noise,
    )
    watch = stopwatch if stopwatch is not None else Stopwatch()
    with watch.stage("reference"):
        loaded = association.resolve_reference(reference, stream)  # before any work: a bad path fails fast
    fitted = _fitted_run(stream, bias, asked)
    with _compiling_ahead(compile_ahead, specs, len(stream) - 1, renormalize, fitted, watch, progress):
        prepared, ref, ex = _explained(stream, loaded, reference is not None, asked, bias, pol, watch, progress)
    opts: dict[str, Any] = {"omega_frame": omega_frame, "renormalize": renormalize, "keep_samples": keep_samples}
    opts["gimbal_margin_deg"] = gimbal_margin_deg
    return _runs(stream, prepared, ref, ex, specs, noise=asked.noise, watch=watch, progress=progress, **opts)


def _fitted_run(stream: GyroStream, bias: str | ArrayLike, asked: _Asked) -> RunSpec | None:
    """The run the "align and bias" stage integrates, when it fits the bias, the offset or the rotation."""
    if parse_bias(bias) is not BiasMode.FIT and not asked.offset_auto and not isinstance(asked.frame, str):
        return None
    return bias_stage.fit_run(stream)  # the bias fit's, and the calibration fit's (_joint)


def _explained(  # noqa: PLR0917
    stream: GyroStream,
    loaded: OrientationSeries | None,
    given: bool,
    asked: _Asked,
    bias: str | ArrayLike,
    pol: TimingPolicy,
    watch: Stopwatch,
    progress: bool = False,
) -> tuple[quality.Prepared, OrientationSeries | None, Explanation]:
    """The quality and "align and bias" stages: the repaired stream, its reference and the estimates.

    The reference drift is measured against is ``loaded`` where one was ``given``, else the stream's own.
    """
    with watch.stage("quality"):
        prepared = quality.prepare(stream, pol, progress)
    with watch.stage("align and bias"):
        ref = loaded if given else prepared.stream.reference
        return prepared, ref, explain(asked, bias, prepared, ref, pol, progress)


@contextmanager
def _compiling_ahead(  # noqa: PLR0917
    enabled: bool,
    specs: Sequence[RunSpec],
    n_intervals: int,
    renormalize: str | int,
    fitted: RunSpec | None,
    watch: Stopwatch,
    progress: bool,
) -> Iterator[None]:
    """Runs to compile shared with a second process, while the ``with`` block runs; finished as it ends.

    The runs that need compiling are split in two shares that compile no
    kernel twice (:func:`imuprop.integration.compile_shares`), the run a fit
    integrates (``fitted``) counted on this side, since the fit compiles it
    here as it starts. The second share goes to a second process
    (:func:`imuprop.integration.start_compile`), started before the stream is
    repaired and aligned, so that it compiles while this process does that; as
    the block ends, this process compiles the first share and waits for the
    second process, in the ``compile`` stage, and loads there every run's
    kernels from numba's cache. Runs that share everything still send their
    joins there, when long enough to be split. With one core, or when the runs cannot be
    split, this process compiles them all there: a run's stage is its
    integration, not its compile or its load. Without ``enabled`` it does nothing,
    and each run compiles as it starts. A second process still running on
    the way out (the block failed) is stopped.
    """
    child: subprocess.Popen[bytes] | None = None
    mine: list[str] = []
    labels = list(dict.fromkeys(spec.label for spec in specs))
    anyway = [] if fitted is None else [fitted.label]
    if enabled and n_intervals > 0:
        with watch.stage("compile"):
            mine, theirs = integration.compile_shares(labels, n_intervals, renormalize, here_anyway=anyway)
            if theirs and threads() > 1:
                child = integration.start_compile(theirs)
            if child is None:
                mine += theirs
        if child is not None:
            runs = ", ".join(label.removesuffix("/split").removesuffix("/join") for label in theirs)
            what = "join" if all(label.endswith("/join") for label in theirs) else "integrator"
            notice(f"compiling the {runs} {what}{'s' if len(theirs) > 1 else ''} once, in a second process",
                   enabled=progress)  # fmt: skip

    try:
        yield
        if enabled and n_intervals > 0:  # the block ran to its end: its runs are integrated next
            with watch.stage("compile"):
                integration.compile_runs(mine, progress=progress)
                if child is not None:
                    child.wait()
                # What is cached (by the second process, or by an earlier command) is loaded here too: a
                # first load in a process costs 0.3-0.5 s, which a run's stage would otherwise show.
                ready = integration.run_labels(labels, n_intervals, renormalize)
                integration.compile_runs([r for r in ready if r not in mine], progress=progress)
    finally:
        if child is not None and child.poll() is None:
            child.terminate()
            child.wait()


def _runs(
    stream: GyroStream,
    prepared: quality.Prepared,
    ref: OrientationSeries | None,
    ex: Explanation,
    specs: Sequence[RunSpec],
    *,
    noise: NoiseModel | None,
    watch: Stopwatch,
    progress: bool,
    keep_samples: bool = True,
    **opts: Any,
) -> PipelineResult:
    """Integrate every run, score it, set it against the noise envelope and build the report, timing each."""
    alignment = ex.alignment
    bias_rad_s = np.array(ex.bias.rad_s, dtype=np.float64)
    # What a gap bridged by the ω model cost each run is measured across it (Drift.gaps_deg).
    gaps_ns = [(e.t0_ns, e.t1_ns) for e in quality.bridged_gaps(prepared.events)]
    if not keep_samples:
        scoring = _scored_in_groups(ex, specs, gaps_ns, watch=watch, progress=progress, **opts)
    else:
        trajectories = []
        for spec in specs:
            with watch.stage(f"integrate {spec.label}"):
                trajectories.append(_integrate(ex, spec, progress=progress, **opts))
        with watch.stage("metrics"):
            scoring = metrics.score(
                trajectories, alignment.reference_wxyz, alignment.drift_mask, gaps_ns=gaps_ns, progress=progress
            )
            if noise is not None:
                scoring = replace(scoring, runs=tuple(_with_envelope(o, noise) for o in scoring.runs))
    env = None if noise is None else noise_envelope.envelope(noise, scoring.results[0])
    with watch.stage("report"):
        built = report.build(stream, prepared, alignment, ex.bias, scoring, calibration=ex.info, envelope=env)
    built = replace(built, timings_s=dict(watch.seconds))
    return PipelineResult(
        alignment.work, scoring.runs, ref, alignment.reference_wxyz, bias_rad_s, built, alignment.drift_mask
    )


def _scored_in_groups(
    ex: Explanation,
    specs: Sequence[RunSpec],
    gaps_ns: Sequence[tuple[int, int]],
    *,
    watch: Stopwatch,
    progress: bool,
    **opts: Any,
) -> metrics.Scoring:
    """Every run integrated and scored a few at a time, only its summary kept: the report's figures in little memory.

    The runs the scoring measures others against (:func:`imuprop.metrics.yardsticks`)
    are integrated first and held to the end; the others, as many at a time
    as there are threads to score them on, are dropped once scored. The
    summaries are those :func:`imuprop.metrics.score` gives; the scoring has no
    per-sample runs.
    """
    alignment = ex.alignment
    kinds = [(spec.method, spec.solver, spec.omega) for spec in specs]
    sticks = metrics.yardsticks(kinds, reference=alignment.reference_wxyz is not None)

    def integrated(i: int) -> Any:
        with watch.stage(f"integrate {specs[i].label}"):
            return _integrate(ex, specs[i], progress=progress, **opts)

    held = {i: integrated(i) for i in dict.fromkeys(k for k in (sticks.index, sticks.baseline) if k is not None)}
    results: list[RunResult] = []
    size = threads()
    for group in (range(k, min(k + size, len(specs))) for k in range(0, len(specs), size)):
        trajectories = [held[i] if i in held else integrated(i) for i in group]
        with watch.stage("metrics"):
            scored = metrics.score_runs(
                trajectories,
                group,
                sticks,
                held,
                reference_wxyz=alignment.reference_wxyz,
                drift_mask=alignment.drift_mask,
                gaps_ns=gaps_ns,
                progress=progress,
            )
        results.extend(out.result for out in scored)
        del trajectories, scored  # the group's samples go before the next group's are made
    return metrics.Scoring((), sticks.against, sticks.index, sticks.note, results=tuple(results))


def _with_envelope(out: RunOutput, noise: NoiseModel) -> RunOutput:
    """The run with the noise envelope over its samples (``RunResult.predicted_drift``, drawn by the figures)."""
    predicted = noise_envelope.predicted_drift(noise, out.trajectory.t_ns)
    return replace(out, result=replace(out.result, predicted_drift=predicted))


def _integrate(
    ex: Explanation,
    spec: RunSpec,
    *,
    omega_frame: str,
    renormalize: str | int,
    gimbal_margin_deg: float,
    progress: bool = False,
) -> Any:
    """One run over the aligned stream: the bias subtracted, or the calibration model's rates integrated."""
    alignment = ex.alignment
    work, run_bias = alignment.work, np.array(ex.bias.rad_s, dtype=np.float64)
    if ex.calibration is not None and not ex.calibration.is_constant_bias:
        work, run_bias = work.replace(omega_b=ex.calibration.correct(work)), np.zeros(3)
    return segments.integrate_run(
        work,
        ex.parts,
        alignment.q0_wxyz,
        alignment.reference_wxyz,
        spec,
        omega_frame=omega_frame,
        bias_rad_s=run_bias,
        renormalize=renormalize,
        gimbal_margin_deg=gimbal_margin_deg,
        progress=progress,
    )


def _asked(
    *,
    time_offset_ns: int | str,
    max_time_offset_ns: int,
    frame_rotation: str | ArrayLike | None,
    fit: str,
    bias_drift_s: float | None,
    omega_frame: str,
    align: str,
    initial: str | ArrayLike,
    noise: NoiseModel | str | Path | None,
) -> _Asked:
    """The estimates asked for, checked."""
    auto = isinstance(time_offset_ns, str)
    if auto and str(time_offset_ns).strip().lower() != "auto":
        raise ConfigError(f"time_offset_ns {time_offset_ns!r}: expected nanoseconds or 'auto'", param="time_offset")
    bound = check_number(max_time_offset_ns, "max_time_offset", "nanoseconds > 0 within int64", within=(0, 2**63))
    if bias_drift_s is not None:
        check_number(bias_drift_s, "bias_drift_s", "seconds > 0", within=(0.0, float("inf")))
    if not (noise is None or isinstance(noise, NoiseModel | str | Path)):
        raise ConfigError(f"noise {noise!r}: expected a NoiseModel or the path of a noise JSON", param="noise")
    return _Asked(
        offset_ns=0 if auto else check_time_offset_ns(time_offset_ns),
        offset_auto=auto,
        max_offset_ns=max(1, round(bound)),
        frame=parse_frame_rotation(frame_rotation),
        model=calibrate.ModelSpec(choice(FitModel, fit, "fit"), bias_drift_s),
        omega_frame=omega_frame,
        align=align,
        initial=initial,
        noise=noise_envelope.load_noise(noise) if isinstance(noise, (str, Path)) else noise,
    )


def with_timings(result: PipelineResult, stopwatch: Stopwatch) -> PipelineResult:
    """``result`` with its report's ``timings_s`` brought up to date (stages timed after :func:`run`: writers)."""
    return replace(result, report=replace(result.report, timings_s=dict(stopwatch.seconds)))


def compare(stream: GyroStream, **options: Any) -> Report:
    """:func:`run` over :data:`imuprop.options.DEFAULT_RUNS` (unless ``runs`` is given); only the report."""
    options.setdefault("runs", DEFAULT_RUNS)
    options.setdefault("keep_samples", False)
    return run(stream, **options).report


__all__ = ["Explanation", "PipelineResult", "RunOutput", "compare", "explain", "run", "with_timings"]
