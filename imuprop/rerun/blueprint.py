"""The layout the viewer opens a recording on.

The window is four rows: the 3D views (one per run, up to six side by side,
never an empty cell); the plots, two to a row, each titled
with its quantity and unit (half the window wide, so that the time axis has
room for labelled ticks); the colour key; the event log, the window's width.
The plots draw no legend of their own (a legend inside a plot covers its
lines): the key names every colour, the runs, the reference and the ω axes.
Every plot's time axis spans the stream and its value axis the data, with a
margin.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from imuprop import so3
from imuprop.columns import euler_rpy_rad, numerical_columns
from imuprop.rerun.layout import (
    EULER_ANGLES,
    REFERENCE,
    TIMELINE_ELAPSED,
    WINDOW_SIZE,
    eps_orders,
    grid_rows,
    labelled_range,
    padded_range,
    run_names,
)

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

# A fixed camera: the default one re-frames the scene as the body turns, which
# would hide the rotation it is meant to show.
_EYE = rrb.EyeControls3D(
    kind="Orbital", position=(1.0, -1.25, 0.75), look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 0.0, 1.0)
)
_NO_LEGEND = rrb.PlotLegend(visible=False)
LEGEND_VIEW = "legend"
# Row shares of the window: 3D views, one row of plots (times the rows), the key, the event log.
_SHARES = (2.2, 1.9, 0.9, 1.5)
# Points of a plot's row that are not its value axis (title bar, time-axis labels), and
# the spacing the viewer needs between two labelled value ticks.
_PLOT_CHROME_PX = 48.0
_LABEL_PX = 26.0
EVENTS_VIEW = "events (time since the first sample)"


def view_titles(result: PipelineResult) -> dict[str, str]:
    """Plot origin → view title (quantity and unit), for the plots this result has, in layout order."""
    titles: dict[str, str] = {}
    against = next((o.result.drift.against for o in result.runs if o.result.drift is not None), None)
    if against is not None:
        titles["plots/drift"] = f"drift vs {against} (deg)"
    for angle in EULER_ANGLES:
        titles[f"plots/euler/{angle}"] = f"{angle} (deg, ZYX)"
    titles["plots/gyro"] = "ω_b as recorded (rad/s)"
    if any(o.trajectory.method != "euler" for o in result.runs):
        titles["plots/numerical"] = "numerical drift, log10(|x| / 2.2e-16): x = |q| - 1, |R^T R - I|_F, det R - 1"
    return titles


def _euler_deg(result: PipelineResult) -> list[NDArray[np.float64]]:
    """(roll, pitch, yaw) ``(N, 3)`` in degrees of each run, then of the reference where it has a value."""
    out = [np.degrees(euler_rpy_rad(o.trajectory)) for o in result.runs]
    if result.reference_wxyz is not None:
        ok = np.isfinite(result.reference_wxyz).all(axis=1)
        out.append(np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(result.reference_wxyz[ok]))))
    return out


def _values(result: PipelineResult, origin: str, euler_deg: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """The values the plot at ``origin`` draws, for its value axis (``euler_deg`` as :func:`_euler_deg`)."""
    if origin == "plots/drift":
        return [o.error_deg for o in result.runs if o.error_deg is not None]
    if origin == "plots/gyro":
        return [result.stream.omega_b]
    if origin == "plots/numerical":
        return [eps_orders(v) for o in result.runs for v in numerical_columns(o.trajectory).values()]
    k = EULER_ANGLES.index(origin.rsplit("/", 1)[1])
    return [e[:, k] for e in euler_deg]


def _time_axis(result: PipelineResult) -> rrb.TimeAxis:
    t_ns = result.stream.t_ns
    end_ns = int(t_ns[-1] - t_ns[0]) if t_ns.size > 1 else 1
    return rrb.TimeAxis(
        view_range=rr.TimeRange(
            start=rr.TimeRangeBoundary.absolute(nanos=0), end=rr.TimeRangeBoundary.absolute(nanos=end_ns)
        )
    )


def _plot_height_px(plot_rows: int) -> float:
    """The value axis's length in a plot at :data:`WINDOW_SIZE`, for :func:`labelled_range`."""
    shares = _SHARES[0] + _SHARES[1] * plot_rows + _SHARES[2] + _SHARES[3]
    content = WINDOW_SIZE[1] - 70.0  # the viewer's top bar and time panel
    return content * _SHARES[1] / shares - _PLOT_CHROME_PX


def _plots(result: PipelineResult) -> list[rrb.View]:
    """Drift (when a run has it), roll, pitch, yaw, ω, numerical drift (unless every run is Euler)."""
    views: list[rrb.View] = []
    titles = view_titles(result)
    height = _plot_height_px(len(grid_rows(len(titles), per_row=2)))
    euler_deg = _euler_deg(result)  # the three angle plots share it
    for origin, title in titles.items():
        span = padded_range(*_values(result, origin, euler_deg))
        if span is not None:
            span = labelled_range(*span, length_px=height, label_px=_LABEL_PX)
        views.append(
            rrb.TimeSeriesView(
                origin=origin,
                name=title,
                plot_legend=_NO_LEGEND,
                axis_x=_time_axis(result),
                axis_y=rrb.ScalarAxis(range=span, zoom_lock=False) if span is not None else None,
            )
        )
    return views


def _rows(views: Sequence[rrb.View], sizes: Sequence[int]) -> list[rrb.Container | rrb.View]:
    """``views`` in rows of ``sizes`` cells: every cell filled, a short row's cells wider."""
    rows: list[rrb.Container | rrb.View] = []
    i = 0
    for size in sizes:
        cells = list(views[i : i + size])
        rows.append(cells[0] if size == 1 else rrb.Horizontal(*cells))
        i += size
    return rows


def _legend(result: PipelineResult) -> rrb.Spatial2DView:
    """The colour key, one entry per run, the reference (if any), ω x, y, z, left to right (``log_legend``)."""
    entries = len(result.runs) + (result.reference_wxyz is not None) + 3
    return rrb.Spatial2DView(
        origin="legend",
        name=LEGEND_VIEW,
        visual_bounds=rrb.VisualBounds2D(x_range=[-1.0, 2.0 * max(entries, 9) - 1.0], y_range=[-0.15, 0.3]),
    )


def _events() -> rrb.TextLogView:
    """The event log: its time, level and text only (the entity path is always ``events``)."""
    return rrb.TextLogView(
        origin="events",
        name=EVENTS_VIEW,
        columns=rrb.TextLogColumns(timeline_columns=[TIMELINE_ELAPSED], text_log_columns=["LogLevel", "Body"]),
    )


def blueprint(result: PipelineResult) -> rrb.Blueprint:
    """The layout the viewer opens on, named after the input file (module docstring).

    One 3D view per run, each showing that run's body over the reference's
    labelled wireframe (when there is a reference).
    """
    title = Path(result.stream.source).name or str(result.stream.source)
    names = run_names([o.trajectory.label for o in result.runs])
    ref = [f"+ world/{REFERENCE}/**"] if result.reference_wxyz is not None else []
    bodies: list[rrb.View] = [
        rrb.Spatial3DView(
            origin="world", contents=[f"+ world/{name}/**", *ref], name=o.trajectory.label, eye_controls=_EYE
        )
        for name, o in zip(names, result.runs, strict=True)
    ] or [rrb.Spatial3DView(origin="world", name="orientation", eye_controls=_EYE)]
    plots = _plots(result)
    plot_rows = grid_rows(len(plots), per_row=2)
    # Up to six bodies side by side; more in rows of at most six, the top row the fullest.
    top = _rows(bodies, grid_rows(len(bodies), per_row=-(-len(bodies) // -(-len(bodies) // 6))))
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Vertical(*top, name="orientation") if len(top) > 1 else top[0],
            rrb.Vertical(*_rows(plots, plot_rows), name="plots"),
            _legend(result),
            _events(),
            row_shares=[_SHARES[0] * len(top) ** 0.5, _SHARES[1] * len(plot_rows), _SHARES[2], _SHARES[3]],
            name=title,
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE_ELAPSED, play_state="paused", state="collapsed"),
    )


__all__ = ["EVENTS_VIEW", "LEGEND_VIEW", "blueprint", "view_titles"]
