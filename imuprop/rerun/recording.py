"""A pipeline result as one Rerun recording: logged into a stream, or saved as an ``.rrd`` file.

One command run is one recording, application id ``imuprop``; its entities are
listed in :mod:`imuprop.rerun.entities`, its decimation in :mod:`imuprop.rerun.layout`.
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import TYPE_CHECKING

import rerun as rr

from imuprop.errors import OutputError
from imuprop.outputs import atomic_path, check_output
from imuprop.palette import run_color
from imuprop.rerun import entities
from imuprop.rerun.blueprint import blueprint
from imuprop.rerun.layout import APPLICATION_ID, MAX_TRANSFORMS, REFERENCE, RecordingLayout, decimation, run_names

if TYPE_CHECKING:
    from imuprop.model import Event
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress


def _own_events(result: PipelineResult, index: int) -> list[Event]:
    """The report's events that concern run ``index``: all but other runs' own events."""
    others = [e for j, o in enumerate(result.runs) if j != index for e in o.trajectory.events]
    return [e for e in result.report.events if not any(e is o for o in others)]


def _owners(result: PipelineResult) -> list[str | None]:
    """Per report event, the label of the run whose own event it is, or ``None`` for the stream's."""
    return [
        next((o.trajectory.label for o in result.runs if any(e is own for own in o.trajectory.events)), None)
        for e in result.report.events
    ]


def log_result(
    rec: rr.RecordingStream,
    result: PipelineResult,
    *,
    max_transforms: int = MAX_TRANSFORMS,
    bar: Progress | None = None,
) -> RecordingLayout:
    """Log everything of ``result`` into an open recording stream.

    Args:
        rec: the recording stream (its sink already set).
        result: what :func:`imuprop.pipeline.run` returned.
        max_transforms: decimation threshold of the orientation rows, per entity.
        bar: advanced by each run's samples once it is logged.

    Returns:
        The layout written (entity names and row counts).
    """
    t_ns = result.stream.t_ns
    t0_ns = int(t_ns[0]) if t_ns.size else 0
    names = run_names([o.trajectory.label for o in result.runs])
    keep = decimation(t_ns.size, max_transforms)
    stride = int(keep[1] - keep[0]) if keep.size > 1 else 1
    transform_rows: dict[str, int] = {}
    drift_rows: dict[str, int] = {}

    # The viewer draws a plot's series in entity-path order: each is widened by the
    # number drawn over it, so that runs that agree still all show.
    series = [*names, *([REFERENCE] if result.reference_wxyz is not None else [])]
    below = {n: sum(m > n for m in series) for n in series}
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    entities.log_gyro(rec, result.stream, t0_ns=t0_ns)
    if result.reference_wxyz is not None:
        rows = entities.log_reference(rec, t_ns, result.reference_wxyz, keep, t0_ns=t0_ns, below=below[REFERENCE])
        transform_rows[f"world/{REFERENCE}"] = rows
    for i, (name, out) in enumerate(zip(names, result.runs, strict=True)):
        color = run_color(i)
        transform_rows[f"world/{name}"] = entities.log_orientation(
            rec, name, out.trajectory, keep, t0_ns=t0_ns, color=color, below=below[name]
        )
        entities.log_numerical(rec, name, out.trajectory, t0_ns=t0_ns, color=color, below=below[name])
        if out.error_deg is not None:
            against = out.result.drift.against if out.result.drift is not None else "reference"
            drift_rows[f"plots/drift/{name}"] = entities.log_drift(
                rec,
                name,
                out.trajectory,
                out.error_deg,
                _own_events(result, i),
                against=against,
                t0_ns=t0_ns,
                color=color,
                below=below[name],
            )
        if bar is not None:
            bar.advance(out.trajectory.t_ns.size)
    event_rows = entities.log_events(rec, list(result.report.events), t0_ns=t0_ns, owners=_owners(result))
    entities.log_legend(rec, [o.trajectory.label for o in result.runs], reference=result.reference_wxyz is not None)
    return RecordingLayout(names, transform_rows, stride, drift_rows, event_rows)


def new_recording(result: PipelineResult, recording_id: str | None = None) -> rr.RecordingStream:
    """A fresh recording stream (application ``imuprop``) named after the input file, with no sink yet."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rec.send_recording_name(Path(result.stream.source).name or str(result.stream.source))
    return rec


def save(
    path: Path,
    result: PipelineResult,
    *,
    max_transforms: int = MAX_TRANSFORMS,
    recording_id: str | None = None,
    bar: Progress | None = None,
) -> RecordingLayout:
    """Write ``result`` to an ``.rrd`` file, blueprint included.

    Args:
        path: the ``.rrd`` file.
        result: what :func:`imuprop.pipeline.run` returned.
        max_transforms: decimation threshold of the orientation rows, per entity.
        recording_id: the recording's id (default: a fresh UUID).
        bar: advanced by each run's samples once it is logged.

    Returns:
        The layout written.

    Raises:
        OutputError: the folder is missing or the file cannot be written.
    """
    path = check_output(path, suffixes=(".rrd",), option="the recording")
    with atomic_path(path) as tmp:
        rec = new_recording(result, recording_id)
        try:
            rec.save(tmp, default_blueprint=blueprint(result))
            layout = log_result(rec, result, max_transforms=max_transforms, bar=bar)
            rec.flush()
        except RuntimeError as exc:  # the SDK reports sink failures (no space, unwritable file) this way
            raise OutputError(f"{path}: cannot write the recording: {' '.join(str(exc).split())}") from None
        finally:
            # Closing the sink writes the file's footer (its chunk manifest) before the file is renamed.
            rec.disconnect()
    return layout


__all__ = ["log_result", "new_recording", "save"]
