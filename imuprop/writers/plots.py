"""Static figures for papers: ``.png``, ``.pdf`` or ``.svg``, drawn with matplotlib.

One figure, four rows, every axis labelled with its unit:

1. drift of each run against time (total solid, tilt dashed, heading dotted),
   the report's events shaded, against what the report names;
2. roll, pitch and yaw (ZYX, degrees), one panel each, runs as series and the
   reference in black, lines broken where an angle wraps across ±180°;
3. ω_b per axis in rad/s, as recorded;

Each run has its colour of :mod:`imuprop.palette` (the viewer's). The data drawn
are the pipeline's own arrays (the report's per-sample error, the runs' angles,
the stream's rates): :func:`figure` returns the figure before it is saved, so
that what it draws can be read back. A series of more than 4·:data:`BINS`
samples is drawn through its M4 rows (:func:`m4_rows`): the first, last, lowest
and highest sample of each span of time half as wide as a pixel column of its
panel at :data:`DPI` (:data:`BINS` spans for the full width). That draws the
same line but for a few pixels at the edges of a noisy band (a test renders
both: under 0.4 % of a panel's pixels differ by more than 96 levels of 255),
and the benchmark's 10⁶-sample log's figure in 7.5 s instead of 17.
A predicted noise envelope is drawn around each run's drift when the run
carries one (:func:`predicted_envelope`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.columns import break_wraps, euler_rpy_rad
from imuprop.outputs import atomic_path
from imuprop.palette import AXIS_COLORS, REFERENCE_ON_LIGHT, hex_color, run_color

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from imuprop.metrics import RunOutput
    from imuprop.pipeline import PipelineResult
    from imuprop.progress import Progress

SUFFIXES = (".png", ".pdf", ".svg")
DPI = 200
#: The figure's width in inches.
WIDTH_IN = 11.0
#: Spans of time a long series is reduced over (:func:`m4_rows`): two a pixel column of the figure's width at
#: :data:`DPI`, and a third of them for a panel of a row of three.
BINS = 2 * round(WIDTH_IN * DPI)
_ANGLES = ("roll", "pitch", "yaw")
_STYLE: Any = {  # matplotlib types its rc keys as a Literal; these are all valid keys
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.2,
}


def _seconds(t_ns: NDArray[np.int64], t0_ns: int) -> NDArray[np.float64]:
    return np.asarray((t_ns - np.int64(t0_ns)) * 1e-9, dtype=np.float64)


def m4_rows(t: NDArray[np.float64], y: NDArray[np.float64], bins: int = BINS) -> NDArray[np.int64]:
    """The rows of a series ``(t, y)`` that draw it at ``bins`` columns: M4, with its breaks kept.

    ``t`` ``(N,)`` increasing; ``y`` ``(N,)``, NaN where the line breaks. Every row
    when N ≤ 4·``bins``; otherwise, for each of ``bins`` equal spans of ``t``,
    the first and last row and the rows of the lowest and highest finite ``y``,
    and the first and last row of every run of NaN. Increasing row numbers.
    """
    n = t.size
    if n <= 4 * bins:
        return np.arange(n, dtype=np.int64)
    span = float(t[-1] - t[0]) or 1.0
    column = np.minimum(((t - t[0]) * (bins / span)).astype(np.int64), bins - 1)
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    ends = np.r_[starts[1:], n] - 1
    missing = np.isnan(y)
    lengths = ends - starts + 1
    keep = [starts, ends]
    for fill, reduce in ((np.inf, np.minimum), (-np.inf, np.maximum)):
        v = np.where(missing, fill, y)
        best = np.repeat(reduce.reduceat(v, starts), lengths)
        hits = np.flatnonzero((v == best) & ~missing)
        keep.append(hits[np.r_[True, column[hits[1:]] != column[hits[:-1]]]] if hits.size else hits)
    edges = np.flatnonzero(np.diff(missing.astype(np.int8)))  # the last row before each change
    keep += [edges, edges + 1]
    return np.unique(np.concatenate(keep))


def _plot(ax: Axes, t: NDArray[np.float64], y: NDArray[np.float64], bins: int, **style: Any) -> None:
    """``ax.plot`` of the series through its :func:`m4_rows` at ``bins`` columns."""
    rows = m4_rows(t, y, bins)
    ax.plot(t[rows], y[rows], **style)


def predicted_envelope(out: RunOutput) -> tuple[NDArray[np.int64], NDArray[np.float64]] | None:
    """A run's predicted drift envelope ``(t_ns, bound_deg)`` from a noise model, or ``None``.

    This is where a noise model's prediction enters the figure: a run whose
    result carries ``predicted_drift`` (an object with ``t_ns`` and ``bound_deg``)
    gets it shaded around its drift. Without one nothing is drawn.
    """
    predicted = getattr(out.result, "predicted_drift", None)
    if predicted is None:
        return None
    return np.asarray(predicted.t_ns, dtype=np.int64), np.asarray(predicted.bound_deg, dtype=np.float64)


def _width(i: int, n: int) -> float:
    """Line width of run ``i`` of ``n``: each wider than those drawn after it, so runs that agree all show."""
    return 1.2 + 1.3 * (n - 1 - i)


def _shade_events(ax: Axes, result: PipelineResult, t0_ns: int) -> None:
    for k, event in enumerate(result.report.events):
        t0, t1 = (event.t0_ns - t0_ns) * 1e-9, (event.t1_ns - t0_ns) * 1e-9
        ax.axvspan(t0, max(t1, t0 + 1e-3), color="0.6", alpha=0.25, lw=0, label="events" if k == 0 else None)


def _drift(ax: Axes, result: PipelineResult, t0_ns: int) -> None:
    from matplotlib.lines import Line2D

    against = result.report.drift_against or "nothing"
    for i, out in enumerate(result.runs):
        if out.error_deg is None:
            continue
        color, t = hex_color(run_color(i)), _seconds(out.trajectory.t_ns, t0_ns)
        label = out.trajectory.label
        width = _width(i, len(result.runs))
        _plot(ax, t, out.error_deg, BINS, color=color, lw=width, label=label, gid=f"drift/{label}")
        if out.error is not None:
            _plot(ax, t, np.degrees(out.error.tilt_rad), BINS, color=color, ls="--", gid=f"tilt/{label}")
            _plot(ax, t, np.degrees(out.error.heading_rad), BINS, color=color, ls=":", gid=f"heading/{label}")
        envelope = predicted_envelope(out)
        if envelope is not None:
            ax.fill_between(_seconds(envelope[0], t0_ns), 0.0, envelope[1], color=color, alpha=0.15, lw=0)
    _shade_events(ax, result, t0_ns)
    ax.set_title(f"drift against {against}")
    ax.set_xlabel("time since the first sample (s)")
    ax.set_ylabel("error (deg)")
    # One entry per run (its colour), then what the line styles mean.
    handles, labels = ax.get_legend_handles_labels()
    for style, name in (("-", "total"), ("--", "tilt"), (":", "heading")):
        handles.append(Line2D([], [], color="0.3", ls=style))
        labels.append(name)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _euler(axes: list[Axes], result: PipelineResult, t0_ns: int) -> None:
    series: list[tuple[str, str, NDArray[np.int64], NDArray[np.float64]]] = [
        (o.trajectory.label, hex_color(run_color(i)), o.trajectory.t_ns, np.degrees(euler_rpy_rad(o.trajectory)))
        for i, o in enumerate(result.runs)
    ]
    widths = [_width(i, len(series)) for i in range(len(series))]
    if result.reference_wxyz is not None:
        ok = np.isfinite(result.reference_wxyz).all(axis=1)
        rpy = np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(result.reference_wxyz[ok])))
        # Under the runs, wide and faint: a run that follows it stays visible on top.
        series.append(("reference", hex_color(REFERENCE_ON_LIGHT), result.stream.t_ns[ok], rpy))
        widths.append(max(widths, default=1.0) + 3.0)
    for k, (ax, angle) in enumerate(zip(axes, _ANGLES, strict=True)):
        for j, (label, color, t_ns, rpy_deg) in enumerate(series):
            t, values = break_wraps(t_ns, rpy_deg[:, k])
            faint = {"alpha": 0.3, "zorder": 1} if label == "reference" else {"zorder": 2 + j}
            style = {"color": color, "lw": widths[j], "label": label, "gid": f"{angle}/{label}", **faint}
            _plot(ax, _seconds(t, t0_ns), values, BINS // 3, **style)
        ax.set_title(f"{angle} (ZYX)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{angle} (deg)")
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _omega(axes: list[Axes], result: PipelineResult, t0_ns: int) -> None:
    t = _seconds(result.stream.t_ns, t0_ns)
    for k, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        _plot(ax, t, result.stream.omega_b[:, k], BINS // 3, color=hex_color(AXIS_COLORS[k]), gid=f"omega/{axis}")
        ax.set_title(f"ω_b {axis} as recorded")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"ω {axis} (rad/s)")


def figure(result: PipelineResult) -> Figure:
    """The figure of ``result`` (module docstring), not yet saved; its lines carry ``gid`` names.

    ``drift/<run>``, ``tilt/<run>``, ``heading/<run>`` (degrees), ``<angle>/<run>``
    and ``<angle>/reference`` (degrees, NaN at wraps), ``omega/<axis>`` (rad/s);
    x in seconds since the stream's first sample.
    """
    from matplotlib import rc_context
    from matplotlib.figure import Figure

    t_ns = result.stream.t_ns
    t0_ns = int(t_ns[0]) if t_ns.size else 0
    has_drift = any(o.error_deg is not None for o in result.runs)
    with rc_context(_STYLE):
        fig = Figure(figsize=(WIDTH_IN, 9.5 if has_drift else 6.5), layout="constrained")
        grid = fig.add_gridspec(3 if has_drift else 2, 3)
        row = 0
        if has_drift:
            _drift(fig.add_subplot(grid[0, :]), result, t0_ns)
            row = 1
        _euler([fig.add_subplot(grid[row, k]) for k in range(3)], result, t0_ns)
        _omega([fig.add_subplot(grid[row + 1, k]) for k in range(3)], result, t0_ns)
        fig.suptitle(Path(result.stream.source).name or str(result.stream.source))
    return fig


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Save :func:`figure` of ``result`` to ``path`` (``.png``, ``.pdf`` or ``.svg``, by suffix); one figure.

    ``bar`` is not advanced: the figure is drawn in one piece.
    """
    fig = figure(result)
    options: dict[str, Any] = {"dpi": DPI} if path.suffix.lower() == ".png" else {}
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lower()[1:], **options)
    return [path]


__all__ = ["BINS", "SUFFIXES", "figure", "m4_rows", "predicted_envelope", "write"]
