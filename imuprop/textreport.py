"""The text ``imuprop compare`` prints: an aligned table of runs and a short summary.

The table has one row per run: drift against the yardstick (final, max and
RMS geodesic error in degrees, rate in deg/min, largest tilt error, final
signed heading error), numerical drift (largest |‖q‖ − 1| or ‖RᵀR − I‖_F of
the state), gimbal-lock events (for Euler runs with the largest jump in
departure from the baseline across one), and integration throughput.

The summary states the stream's data quality (gaps, duplicates, backward steps,
non-finite and saturated samples, unit doubts, jitter: the largest few of each
and how they were repaired), what was compared against what, the bias used, the
run that drifts least, and says plainly when the drift is large enough to be a
bias or setup problem rather than a property of the method.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from imuprop.eventdata import payload
from imuprop.metrics import accuracy_rank
from imuprop.model import Event, Report, RunResult
from imuprop.options import Method
from imuprop.quality import bridged_gaps, summary_lines

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

LARGE_DRIFT_DEG = 10.0
"""A final error beyond this is not integration error: the summary warns about it."""
FAST_DRIFT_DEG_PER_MIN = 1.0
"""A final error past :data:`FAST_DRIFT_MIN_DEG` that grew faster than this (60°/h) is warned about too.

It is no integrator's error, and faster than the bias instability of any gyro
worth integrating: an uncorrected turn-on bias, or rates in the wrong unit or frame.
"""
FAST_DRIFT_MIN_DEG = 1.0
"""Below this final error a short log's drift rate is not warned about, however fast."""


def _num(value: float | None, digits: int = 3) -> str:
    """``digits`` decimals, more below 0.1 so that ``digits`` significant digits show; e-notation outside 1e-3 … 1e5."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if value == 0.0:
        return "0"
    if 10.0 ** (-digits) <= abs(value) < 1e5:
        return f"{value:.{max(digits, digits - 1 - math.floor(math.log10(abs(value))))}f}"
    return f"{value:.2e}"


def _rate(samples_per_s: float) -> str:
    if not math.isfinite(samples_per_s):
        return "-"
    if samples_per_s >= 1e6:
        return f"{samples_per_s / 1e6:.1f} M"
    return f"{samples_per_s / 1e3:.0f} k"


def _locks(run: RunResult) -> list[Event]:
    """The run's ``gimbal_lock`` events."""
    return [e for e in run.events if e.kind == "gimbal_lock"]


def _jumps_deg(run: RunResult) -> list[float]:
    """The departure (degrees) across each of the run's gimbal-lock events that has one (:mod:`imuprop.gimbal`)."""
    return [jump for e in _locks(run) if (jump := payload(e, "gimbal_lock").get("jump_deg")) is not None]


def _gimbal(run: RunResult) -> str:
    locks = _locks(run)
    if not locks:
        return "0"
    jumps = _jumps_deg(run)
    if not jumps:
        return str(len(locks))
    worst = max(jumps, key=abs)
    return f"{len(locks)} ({worst:+.3g}°)"


def _numerical(run: RunResult) -> str:
    values = [v for v in (run.max_norm_error, run.max_orthogonality_error) if v is not None]
    return _num(max(values), 2) if values else "-"


def _align(rows: Sequence[Sequence[str]], left: int = 1) -> list[str]:
    """Columns padded to their widest cell; the first ``left`` columns left-aligned, the rest right."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = []
    for row in rows:
        cells = [c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        out.append("  ".join(cells).rstrip())
    return out


def format_table(report: Report) -> str:
    """The aligned table: one row per run (module docstring), header first."""
    header = [
        "run",
        "final°",
        "max°",
        "rms°",
        "°/min",
        "tilt max°",
        "heading°",
        "numerical",
        "gimbal",
        "samples/s",
    ]
    rows: list[list[str]] = [header]
    for run in report.runs:
        d = run.drift
        label = run.label + (" *" if run.yardstick else "")
        if d is None:
            drift_cells = ["-"] * 6
        else:
            tilt: dict[str, Any] = dict(d.tilt)
            heading: dict[str, Any] = dict(d.heading)
            drift_cells = [
                _num(d.final_deg),
                _num(d.max_deg),
                _num(d.rms_deg),
                _num(d.rate_deg_per_min),
                _num(tilt.get("max_deg")),
                _num(heading.get("final_deg")),
            ]
        rows.append([label, *drift_cells, _numerical(run), _gimbal(run), _rate(run.samples_per_s)])
    return "\n".join(_align(rows))


def _rank_key(r: RunResult, figure: float) -> tuple[float, tuple[int, int, int]]:
    # Figures equal to the 4 digits shown: the formulation expected to be more accurate comes first.
    rank = accuracy_rank(r.method, r.solver, r.omega)
    return float(f"{figure:.4g}"), (-rank[0], -rank[1], -rank[2])


def _worst_final(report: Report, leave_out: Sequence[RunResult] = ()) -> RunResult | None:
    with_drift = [r for r in report.runs if r.drift is not None and all(r is not x for x in leave_out)]
    if not with_drift:
        return None
    return min(with_drift, key=lambda r: _rank_key(r, -r.drift.final_deg if r.drift else 0.0))


def _best(report: Report) -> RunResult | None:
    with_drift = [r for r in report.runs if r.drift is not None and not r.yardstick]
    if not with_drift:
        return None
    return min(with_drift, key=lambda r: _rank_key(r, r.drift.max_deg if r.drift else 0.0))


def _bias_line(report: Report) -> str:
    b = report.bias
    vec = "(" + ", ".join(f"{v:.6g}" for v in b.rad_s) + ") rad/s"
    if b.mode == "none":
        return "bias: none subtracted (bias='none')"
    if b.mode == "static":
        seconds = sum(t1 - t0 for t0, t1 in b.still_intervals_ns) * 1e-9
        n = len(b.still_intervals_ns)
        return f"bias: static {vec}, the mean over {n} still interval{'s' if n != 1 else ''} ({seconds:.1f} s)"
    if b.mode == "fit":
        rms = b.rms_deg
        tail = f", RMS error {rms:.3g}° over {b.samples} samples" if rms is not None else ""
        return f"bias: fitted to the reference {vec}{tail}"
    return f"bias: {b.mode} {vec}"


def stream_events(report: Report) -> list[Event]:
    """The report's events about the data (reader and timing checks), without the runs' own (gimbal lock)."""
    run_kinds = {e.kind for r in report.runs for e in r.events}
    return [e for e in report.events if e.kind not in run_kinds]


def data_quality_lines(report: Report, limit: int = 3) -> list[str]:
    """``data quality:`` and, per kind of anomaly, a line with its count and repair and its ``limit`` largest.

    Times are seconds since the first sample (:func:`imuprop.quality.summary_lines`).
    A clean stream gets one line saying so.
    """
    lines = summary_lines(stream_events(report), limit=limit, t0_ns=report.stream.t0_ns)
    if not lines:
        return ["data quality: no gaps, duplicates, backward steps, non-finite or saturated samples"]
    return ["data quality:", *(f"  {line}" for line in lines)]


def format_summary(report: Report) -> str:
    """A few lines: the stream and its data quality, what against what, the bias, the best run, and warnings."""
    lines: list[str] = []
    s = report.stream
    lines.append(f"{report.input.path}: {s.samples} samples over {s.duration_s:.1f} s at {s.rate_hz:.4g} Hz")
    lines.extend(data_quality_lines(report))
    ref = report.reference
    if ref is not None:
        compared = "in its span" if ref.drift_at == "reference_stamps" else "compared"
        parts = [f"{ref.associated} gyro samples {compared}", f"{ref.outside_span} outside its span"]
        if ref.inside_gaps:
            parts.append(f"{ref.inside_gaps} in its gaps")
        if ref.skipped_nonfinite:
            parts.append(f"{ref.skipped_nonfinite} non-finite rows skipped")
        if ref.dropped_duplicates:
            parts.append(f"{ref.dropped_duplicates} rows repeating a stamp dropped")
        if ref.unsorted:
            steps = ref.unsorted
            parts.append(f"rows sorted by time ({steps} step{'s' if steps != 1 else ''} back)")
        if ref.time_offset_ns:
            parts.append(f"shifted by {ref.time_offset_ns * 1e-9:.6g} s")
        lines.append(f"reference: {ref.source} ({', '.join(parts)})")
        if ref.drift_at == "reference_stamps":
            lines.append(
                f"the reference is sparse (rows {ref.spacing_ratio or 0:.3g}× further apart than gyro "
                f"samples): drift is measured at the {ref.drift_samples} gyro samples on its rows, "
                "not against its slerp between them"
            )
    elif report.drift_note:
        lines.append(report.drift_note)
    else:
        lines.append("no reference and a single run: no drift figures")
    lines.append(_bias_line(report))
    lines.extend(explain_lines(report))
    best = _best(report)
    if best is not None and best.drift is not None:
        d = best.drift
        lines.append(
            f"least drift: {best.label}, max {d.max_deg:.3g}°, final {d.final_deg:.3g}° "
            f"over {d.duration_s:.1f} s against {d.against}"
        )
    lines.extend(_warnings(report))
    return "\n".join(lines)


def _offset_lines(report: Report) -> list[str]:
    ref = report.reference
    if ref is None or ref.time_offset is None:
        return []
    t = ref.time_offset
    support = f"correlation {t.correlation:.3f}, RMS rate {t.motion_rad_s:.3g} rad/s"
    if t.refined:
        se = f" ± {t.standard_error_ns * 1e-6:.3g}" if t.standard_error_ns is not None else ""
        held = {"fit": "with the bias fit", "none": "with no bias"}.get(report.bias.mode, "with the bias held")
        return [
            f"time offset: {ref.time_offset_ns * 1e-6:.4g}{se} ms added to the reference's stamps "
            f"(cross-correlation {t.coarse_ns * 1e-6:.4g} ms, {support}; refined {held})"
        ]
    return [
        f"time offset: {ref.time_offset_ns * 1e-6:.4g} ms from the cross-correlation ({support})",
        *([f"WARNING: time offset: {t.note}; the coarse value is kept"] if t.note else []),
    ]


def _frame_line(report: Report) -> list[str]:
    ref = report.reference
    if ref is None or ref.frame_rotation is None:
        return []
    f = ref.frame_rotation
    r, p, y = f.rpy_deg
    se = ""
    if f.standard_error_deg is not None:
        se = f" (± {max(f.standard_error_deg):.2g}°)"
    how = "estimated from the rates and the orientation fit" if f.mode == "auto" else "given"
    q = f.quat_wxyz
    return [
        f"frame rotation (reference body → IMU, {how}): roll {r:.4g}°, pitch {p:.4g}°, yaw {y:.4g}°{se}, "
        f"q_wxyz [{q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f}]"
    ]


def _calibration_lines(report: Report) -> list[str]:
    c = report.calibration
    if c is None:
        return []
    model = c.fit + ("" if c.bias_drift_s is None else f", drift {c.bias_drift_s:g} s ({c.knots} knots)")
    shown = [p for p in c.parameters if not p.name.startswith("bias_") or c.knots == 1]
    params = ", ".join(f"{p.name} {p.value:.6g} ± {p.standard_error:.2g}" for p in shown)
    lines = [f"calibration {model}: RMS {c.rms_deg:.3g}°, max {c.max_deg:.3g}°; {params}"]
    if c.scores:
        pct = round(100 * c.train_fraction)
        scores = "; ".join(
            f"{s.model}: {s.in_sample_rms_deg:.3g}° in, {s.out_of_sample_rms_deg:.3g}° out" for s in c.scores
        )
        lines.append(f"fitted on the first {pct} % and scored on the last {100 - pct} % (RMS): {scores}")
    best = next((s for s in c.scores if s.model == c.best_out_of_sample), None)
    if best is not None:
        lines.append(
            f"the model that explains the drift best out of sample: {best.model} "
            f"({best.out_of_sample_rms_deg:.3g}° RMS on data it never saw)"
        )
        for s in c.scores:
            if s.in_sample_rms_deg < best.in_sample_rms_deg and s.out_of_sample_rms_deg > best.out_of_sample_rms_deg:
                lines.append(
                    f"{s.model} fits the first part better ({s.in_sample_rms_deg:.3g}°) but predicts the rest worse "
                    f"({s.out_of_sample_rms_deg:.3g}°): it memorises rather than explains"
                )
    return lines


def explain_lines(report: Report) -> list[str]:
    """The time offset, frame rotation, calibration model and noise envelope, where estimated."""
    lines = [*_offset_lines(report), *_frame_line(report), *_calibration_lines(report)]
    if report.envelope is not None:
        lines.append(f"noise envelope ({report.envelope.run}): {report.envelope.statement}")
    return lines


def _off(run: RunResult) -> str | None:
    """``run`` ends … off …, when its drift is large (or fast) enough to warn about; ``None`` otherwise."""
    d = run.drift
    if d is None:
        return None
    fast = d.final_deg > FAST_DRIFT_MIN_DEG and d.rate_deg_per_min > FAST_DRIFT_DEG_PER_MIN
    if d.final_deg <= LARGE_DRIFT_DEG and not fast:
        return None
    rate = f"{d.rate_deg_per_min:.1f}°/min"
    return f"{run.label} ends {d.final_deg:.1f}° off {d.against} after {d.duration_s:.1f} s ({rate})"


def _warnings(report: Report) -> list[str]:
    """The warnings of the summary: the run that ends farthest off, when that is no integrator's error.

    A run whose passes through gimbal lock, or the log's bridged gaps, account
    for at least half its final error is warned about for that (no bias
    correction mends it), and the run farthest off among the others is then
    looked at as well; the gaps are warned about once, for the run farthest
    off. An Euler run off where a quaternion or matrix run is not is warned
    about as the Euler formulation's error (:func:`_euler_cause`), and the
    next run off is looked at too. An Euler
    run that passed through gimbal lock with no other method run beside it
    (what a pass cost is measured against one) is warned about without a cause.
    """
    lines: list[str] = []
    explained: list[RunResult] = []
    gaps_said = False
    while (worst := _worst_final(report, explained)) is not None and worst.drift and (off := _off(worst)):
        explained.append(worst)
        if cause := _gimbal_cause(worst, off):
            lines.append(cause)
        elif cause := _gap_cause(report, worst, off):
            lines += [] if gaps_said else [cause]
            gaps_said = True
        elif cause := _euler_cause(report, worst, off):
            lines.append(cause)
        else:
            return lines + _drift_warnings(report, off, worst.drift.against)
    return lines


def _gimbal_cause(run: RunResult, off: str) -> str | None:
    """The warning of a run whose passes through gimbal lock may account for its error (``off``), or ``None``."""
    assert run.drift is not None
    jumps = _jumps_deg(run)  # what its passes through gimbal lock cost it
    if run.method == Method.EULER and len(jumps) < len(_locks(run)):
        return (
            f"WARNING: {off}; it passed through gimbal lock, where Euler angles lose an axis, which may account "
            "for it: compare runs='quat,euler' measures what each pass cost."
        )
    if not jumps or abs(jump := float(sum(jumps))) < 0.5 * run.drift.final_deg:
        return None
    return (
        f"WARNING: {off}: its passes through gimbal lock account for {jump:+.1f}° of it. Euler angles lose an "
        "axis there, which no bias correction mends: method='quat' or method='matrix' has no such singularity."
    )


def _euler_cause(report: Report, run: RunResult, off: str) -> str | None:
    """The warning of an Euler run off where a quaternion or matrix run is not: the formulation's doing, or ``None``.

    Neither a bias nor the rates' unit or frame tells the methods apart (each
    integrates the same rates), but the Euler-angle ODE's rates grow as
    1/cos(pitch): a pass near ±90° pitch that stays outside the gimbal margin
    raises no event, yet costs its steps their accuracy. The run that is not
    off is one other than the yardstick (measured against itself, it is never
    off, whichever of the two is wrong).
    """
    if run.method != Method.EULER:
        return None
    others = [r for r in report.runs if r.method != Method.EULER and not r.yardstick]
    fine = [r for r in others if r.drift is not None and _off(r) is None]
    if not fine:
        return None
    best = min(fine, key=lambda r: r.drift.max_deg if r.drift else 0.0)
    assert best.drift is not None
    return (
        f"WARNING: {off}, where {best.label} stays within {best.drift.max_deg:.3g}°: the Euler-angle ODE alone "
        "departs. Its rates grow as 1/cos(pitch) near ±90° pitch, so a pass close to gimbal lock, though outside "
        "the gimbal margin, costs its steps their accuracy, the more so the coarser the sampling: a wider margin "
        "(gimbal_margin_deg=15) marks such passes and measures what each cost; method='quat' or method='matrix' has "
        "no such singularity."
    )


def _gap_cause(report: Report, run: RunResult, off: str) -> str | None:
    """The warning of a run whose error the log's bridged gaps account for half of or more, or ``None``."""
    assert run.drift is not None
    cost = run.drift.gaps_deg
    if cost is None or cost < 0.5 * run.drift.final_deg:  # an error the gaps reduced is not their doing
        return None
    gaps = bridged_gaps(stream_events(report))
    seconds = sum(payload(e, "gap")["dt_ns"] for e in gaps) * 1e-9
    return (
        f"WARNING: {off}: it grew by {cost:+.1f}° across the log's {len(gaps)} bridged gap(s) ({seconds:.3g} s "
        "without samples), where the ω model stands in for motion the log does not hold, which no bias correction "
        "mends: on_gap='split' starts each segment again from the reference."
    )


def _drift_warnings(report: Report, off: str, against: str) -> list[str]:
    if against != "reference":  # on the same rates: the runs part by their ω models and solvers, at large steps
        return [
            f"WARNING: {off}: the methods disagree, as their ω models and solvers do where the rotation between "
            "samples is large (omega='cubic' with solver='exp' follows it best); if the rates cannot be that "
            "fast, check their unit"
        ]
    if report.bias.mode == "none":
        return [
            f"WARNING: {off} with no bias correction.",
            "WARNING: a constant gyro bias is the usual cause: rerun with bias='fit' (fitted to the reference) "
            "or bias='static' (mean over still intervals).",
        ]
    return [
        f"WARNING: {off} even with bias {report.bias.mode}: check the offset between the clocks "
        "(time_offset='SECONDS'), the reference's frame and its quaternion order (columns='W,X,Y,Z')."
    ]


def format_compare(report: Report) -> str:
    """The table, a blank line, then the summary: what ``imuprop compare`` prints."""
    note = ""
    if any(r.yardstick for r in report.runs):
        note = "\n* the yardstick the others are measured against"
    return f"{format_table(report)}{note}\n\n{format_summary(report)}"


def format_integrate(result: PipelineResult) -> str:
    """What ``imuprop integrate`` prints: the run's final orientation and error, gimbal lock, data-quality findings.

    The first line names the run, the samples integrated, the final q_wxyz and,
    with a yardstick, the final and largest error. Anomalies of the stream
    follow, the largest of each kind (:func:`data_quality_lines`); a clean
    stream adds nothing. A run that passed near gimbal lock says so first,
    with what that did to it. Estimates of the offset, frame, calibration and
    noise envelope follow where asked for (:func:`explain_lines`), then the
    warning ``compare`` gives a run that ends far off its reference, with its
    likely cause.
    """
    run = result.runs[0].result
    q = run.final_quat_wxyz
    line = f"{run.label}: {len(result.stream)} samples, final q_wxyz = [{q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}, {q[3]:.6f}]"
    if run.drift is not None:
        line += f", final error {run.drift.final_deg:.4g}° (max {run.drift.max_deg:.4g}°) against {run.drift.against}"
    lines = [line, *_gimbal_lines(run, result.report.stream.t0_ns)]
    if stream_events(result.report):
        lines += data_quality_lines(result.report, limit=1)
    return "\n".join([*lines, *explain_lines(result.report), *_warnings(result.report)])


def _gimbal_lines(run: RunResult, t0_ns: int) -> list[str]:
    """One line for a run that passed near gimbal lock: how often, the first pass, and what that did to the run."""
    locks = _locks(run)
    if not locks:
        return []
    first = payload(locks[0], "gimbal_lock")
    count = f"{len(locks)} pass{'es' if len(locks) > 1 else ''}"
    where = (
        f"{'the first ' if len(locks) > 1 else ''}at +{(locks[0].t0_ns - t0_ns) * 1e-9:.3f} s for "
        f"{first['samples']} samples, min |cos pitch| {first['min_abs_cos_pitch']:.3g}"
    )
    action = first.get("action")
    said = f"gimbal lock: {count} within {first['margin_deg']:g}° of pitch ±90° ({where})"
    return [f"{said}: {action}" if action else said]


__all__ = [
    "FAST_DRIFT_DEG_PER_MIN",
    "FAST_DRIFT_MIN_DEG",
    "LARGE_DRIFT_DEG",
    "data_quality_lines",
    "explain_lines",
    "format_compare",
    "format_integrate",
    "format_summary",
    "format_table",
    "stream_events",
]
