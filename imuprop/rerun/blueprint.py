"""The layout the viewer opens a recording on."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import rerun.blueprint as rrb

from imuprop.rerun.layout import REFERENCE, TIMELINE_ELAPSED, run_names

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

# A fixed camera: the default one re-frames the scene as the body turns, which
# would hide the rotation it is meant to show.
_EYE = rrb.EyeControls3D(kind="Orbital", position=(1.8, -2.2, 1.3), look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 0.0, 1.0))


def _plots(result: PipelineResult) -> list[rrb.View]:
    """Drift (when a run has it), Euler angles, ω, numerical drift (unless every run is Euler), events."""
    plots: list[rrb.View] = []
    if any(o.error_deg is not None for o in result.runs):
        plots.append(rrb.TimeSeriesView(origin="plots/drift", name="drift (deg)"))
    plots += [
        rrb.TimeSeriesView(origin="plots/euler", name="roll, pitch, yaw (deg)"),
        rrb.TimeSeriesView(origin="plots/gyro", name="ω_b (rad/s)"),
    ]
    if any(o.trajectory.method != "euler" for o in result.runs):
        plots.append(
            rrb.TimeSeriesView(origin="plots/numerical", name="numerical drift (|q|-1, |R^T R - I|, det R - 1)")
        )
    plots.append(rrb.TextLogView(origin="events", name="events"))
    return plots


def blueprint(result: PipelineResult) -> rrb.Blueprint:
    """The layout the viewer opens on: 3D views beside the plots, named after the input file.

    One 3D view per run, each showing that run's body over the reference's wireframe
    (when there is a reference); beside them drift, Euler angles, ω and the event log.
    """
    title = Path(result.stream.source).name or str(result.stream.source)
    names = run_names([o.trajectory.label for o in result.runs])
    ref = [f"+ world/{REFERENCE}/**"] if result.reference_wxyz is not None else []
    views: list[rrb.View] = [
        rrb.Spatial3DView(
            origin="world",
            contents=[f"+ world/{name}/**", *ref],
            name=o.trajectory.label,
            eye_controls=_EYE,
        )
        for name, o in zip(names, result.runs, strict=True)
    ]
    if not views:
        views = [rrb.Spatial3DView(origin="world", name="orientation")]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Grid(*views, name="orientation"),
            rrb.Vertical(*_plots(result), name="plots"),
            column_shares=[3, 2],
            name=title,
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE_ELAPSED, play_state="paused", state="collapsed"),
    )


__all__ = ["blueprint"]
