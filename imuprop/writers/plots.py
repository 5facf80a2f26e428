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
samples is drawn through what :func:`reduce_series` keeps of it, in spans of
time half as wide as a pixel column of its panel at :data:`DPI` (:data:`BINS`
spans for the full width): a span whose samples swing up and down across more
than :data:`TALL` of the panel's range (a dense oscillation, noise) as part of
a band from each span's lowest to its highest sample, stroked as the line is;
every other span through its M4 rows (:func:`m4_rows`: its first, last, lowest
and highest sample). Either draws the pixels the whole line draws but for a
few at the edges of a dense band (a test renders both: under 0.4 % of a
panel's pixels differ by more than 96 levels of 255), and Agg draws a band far
faster than a zigzag across it: ``benchmarks/bench_figure.py`` has the figures.
The runs' angles and every series' reduction are numpy over whole arrays, made
on the process's threads (:func:`imuprop.ordered.in_order`); matplotlib then
draws them in turn.
A predicted noise envelope is drawn around each run's drift when the run
carries one (:func:`predicted_envelope`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from imuprop import so3
from imuprop.columns import break_wraps, euler_rpy_rad
from imuprop.ordered import in_order, threads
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
#: The fraction of a series' range a span's values must cover for :func:`reduce_series` to draw it as a band,
TALL = 1 / 64
#: and the multiple of that height its samples must travel (up and down: a dense oscillation or noise, not a ramp).
SWINGS = 2.0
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


class _Clock:
    """Seconds since the stream's first sample, of each stamp array once: the runs share the stream's stamps."""

    def __init__(self, t0_ns: int) -> None:
        self.t0_ns = t0_ns
        self._seen: dict[int, tuple[NDArray[np.int64], NDArray[np.float64]]] = {}

    def seconds(self, t_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        """``t_ns`` ``(N,)`` as float seconds since ``t0_ns``."""
        seen = self._seen.get(id(t_ns))
        if seen is None or seen[0] is not t_ns:
            seen = (t_ns, np.asarray((t_ns - np.int64(self.t0_ns)) * 1e-9, dtype=np.float64))
            self._seen[id(t_ns)] = seen
        return seen[1]


@dataclass(frozen=True)
class _Spans:
    """A long series cut in equal spans of time: each span's first and last row, and its extremes' rows."""

    starts: NDArray[np.int64]  # (K,) of the spans that have rows
    ends: NDArray[np.int64]
    lowest: NDArray[np.int64]  # (K,) the first row of each span's lowest finite value; -1 where it has none
    highest: NDArray[np.int64]
    broken: NDArray[np.bool_]  # (K,) whether the span has a NaN


def _spans(t: NDArray[np.float64], y: NDArray[np.float64], bins: int) -> _Spans:
    """The spans of ``(t, y)`` at ``bins`` equal spans of ``t`` (:func:`m4_rows`)."""
    n = t.size
    span = float(t[-1] - t[0]) or 1.0
    column = np.minimum(((t - t[0]) * (bins / span)).astype(np.int64), bins - 1)
    starts = np.flatnonzero(np.r_[True, column[1:] != column[:-1]])
    ends = np.r_[starts[1:], n] - 1
    missing = np.isnan(y)
    extremes = []
    for fill, reduce in ((np.inf, np.minimum), (-np.inf, np.maximum)):
        v = np.where(missing, fill, y)
        hits = np.flatnonzero((v == np.repeat(reduce.reduceat(v, starts), ends - starts + 1)) & ~missing)
        first = hits[np.r_[True, column[hits[1:]] != column[hits[:-1]]]] if hits.size else hits
        rows = np.full(starts.size, -1, dtype=np.int64)
        rows[np.searchsorted(starts, first, side="right") - 1] = first
        extremes.append(rows)
    broken = np.maximum.reduceat(missing.astype(np.int8), starts) > 0
    return _Spans(starts, ends, extremes[0], extremes[1], broken)


def m4_rows(t: NDArray[np.float64], y: NDArray[np.float64], bins: int = BINS) -> NDArray[np.int64]:
    """The rows of a series ``(t, y)`` that draw it at ``bins`` columns: M4, with its breaks kept.

    ``t`` ``(N,)`` increasing; ``y`` ``(N,)``, NaN where the line breaks. Every row
    when N ≤ 4·``bins``; otherwise, for each of ``bins`` equal spans of ``t``,
    the first and last row and the rows of the lowest and highest finite ``y``,
    and the first and last row of every run of NaN. Increasing row numbers.
    """
    if t.size <= 4 * bins:
        return np.arange(t.size, dtype=np.int64)
    return _m4(y, _spans(t, y, bins))


def _m4(y: NDArray[np.float64], spans: _Spans) -> NDArray[np.int64]:
    """:func:`m4_rows` of the series of ``spans``."""
    edges = np.flatnonzero(np.diff(np.isnan(y).astype(np.int8)))  # the last row before each change
    extremes = [rows[rows >= 0] for rows in (spans.lowest, spans.highest)]
    return np.unique(np.concatenate([spans.starts, spans.ends, *extremes, edges, edges + 1]))


@dataclass(frozen=True)
class Reduced:
    """A series as :func:`reduce_series` draws it: a line, and bands over its tall spans.

    ``line_x``, ``line_y`` ``(M,)``: rows of the series, NaN where the line
    breaks. ``bands``: for each run of adjacent tall spans, the rows of the
    polygon that is its band, in order around it: the run's first row, each
    span's highest, the run's last row, each span's lowest back to the first.
    """

    line_x: NDArray[np.float64]
    line_y: NDArray[np.float64]
    bands: tuple[NDArray[np.int64], ...] = ()


def reduce_series(
    t: NDArray[np.float64], y: NDArray[np.float64], bins: int = BINS, span: float | None = None
) -> Reduced:
    """What draws the series ``(t, y)`` at ``bins`` columns: its M4 rows, and a band where a span is tall.

    ``t`` ``(N,)`` increasing; ``y`` ``(N,)``, NaN where the line breaks. Every
    row as the line when N ≤ 4·``bins``. Otherwise a span of :func:`m4_rows`'
    spans with no NaN whose values range over more than :data:`TALL` of ``span``
    (the range of the panel's values; by default the series' own) and travel
    more than :data:`SWINGS` times that range (up and down, as a dense
    oscillation or noise does) is tall. A run of tall spans is a band: a
    polygon through the run's first sample, each span's highest sample, its
    last sample and each span's lowest; the line keeps only the run's first
    and last row (it meets the band there and breaks between them). Every
    other span is drawn through its M4 rows. Stroked as the line is, a band
    covers the pixels of the zigzag it replaces, and Agg draws it in a
    fraction of the time (module docstring). A ramp stays a line: its band
    would have no inside, and Agg strokes such a polygon a little wider.
    """
    if t.size <= 4 * bins:
        return Reduced(t, y)
    spans = _spans(t, y, bins)
    rows = _m4(y, spans)
    scale = _span([y]) if span is None else span
    steps = np.abs(np.diff(y, append=y[-1]))
    steps[spans.ends] = 0.0  # from a span's last row to the next span's first
    height = y[spans.highest] - y[spans.lowest]
    with np.errstate(invalid="ignore"):  # a span with a NaN: broken, never tall
        swings = np.add.reduceat(steps, spans.starts) > SWINGS * height
    tall = ~spans.broken & (height > TALL * scale) & swings
    if not tall.any():
        return Reduced(t[rows], y[rows])
    edge = np.diff(np.r_[0, tall.astype(np.int8), 0])
    first, last = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1) - 1  # spans that start and end each run
    # The line: every row outside the runs, and each run's first and last row with a break between them.
    in_tall = np.repeat(tall, spans.ends - spans.starts + 1)[rows]
    kept = rows[~in_tall | np.isin(rows, np.r_[spans.starts[first], spans.ends[last]])]
    after = np.searchsorted(kept, spans.starts[first]) + 1
    line_x, line_y = np.insert(t[kept], after, np.nan), np.insert(y[kept], after, np.nan)
    bands = tuple(
        np.r_[spans.starts[a], spans.highest[a : b + 1], spans.ends[b], spans.lowest[a : b + 1][::-1]]
        for a, b in zip(first, last, strict=True)
    )
    return Reduced(line_x, line_y, bands)


def _span(ys: Sequence[NDArray[np.float64]]) -> float:
    """The range of the finite values of every series in ``ys``; 0 without one."""
    finite = [y for y in ys if y.size and not np.isnan(y).all()]
    if not finite:
        return 0.0
    with np.errstate(invalid="ignore"):  # ±inf: no finite range
        span = float(max(np.nanmax(y) for y in finite) - min(np.nanmin(y) for y in finite))
    return span if np.isfinite(span) else 0.0


Series = tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]  # t, y, the line's style


def _draw(ax: Axes, bins: int, series: Sequence[Series]) -> None:
    """Each series of a panel through :func:`_plot`, its spans judged tall against the range of them all.

    The series are reduced on the process's threads (numpy, which releases
    the GIL over whole arrays), and drawn in turn: matplotlib is not thread-safe.
    """
    span = _span([y for _, y, _ in series])

    def reduced(one: Series) -> Reduced:
        return reduce_series(one[0], one[1], bins, span)

    drawn = in_order(reduced, series, threads(), "imuprop-figure")
    for (t, y, style), reduction in zip(series, drawn, strict=True):
        _plot(ax, t, y, reduction, **style)


def _plot(ax: Axes, t: NDArray[np.float64], y: NDArray[np.float64], drawn: Reduced, **style: Any) -> None:
    """``ax.plot`` of what :func:`reduce_series` kept of the series (``drawn``), and its bands (gid ``<gid>/band``).

    A band has the line's colour, width and z-order, and is opaque: a faint
    line's colour is mixed with the white under it instead, since a band's
    fill and stroke would otherwise overlap at twice its alpha.
    """
    ax.plot(drawn.line_x, drawn.line_y, **style)
    if not drawn.bands:
        return
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_rgb

    alpha = float(style.get("alpha", 1.0))
    color = tuple(alpha * c + (1.0 - alpha) for c in to_rgb(style["color"]))
    gid = style.get("gid")
    polygons = [np.column_stack([t[rows], y[rows]]) for rows in drawn.bands]
    stroke = {"linewidths": style.get("lw", 1.2), "joinstyle": "round", "zorder": style.get("zorder", 2)}
    band = PolyCollection(polygons, facecolors=color, edgecolors=color, **stroke)
    band.set_gid(None if gid is None else f"{gid}/band")
    ax.add_collection(band)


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


def _drift(ax: Axes, result: PipelineResult, clock: _Clock) -> None:
    from matplotlib.lines import Line2D

    against = result.report.drift_against or "nothing"
    series: list[Series] = []
    for i, out in enumerate(result.runs):
        if out.error_deg is None:
            continue
        color, t = hex_color(run_color(i)), clock.seconds(out.trajectory.t_ns)
        label = out.trajectory.label
        width = _width(i, len(result.runs))
        series.append((t, out.error_deg, {"color": color, "lw": width, "label": label, "gid": f"drift/{label}"}))
        if out.error is not None:
            series.append((t, np.degrees(out.error.tilt_rad), {"color": color, "ls": "--", "gid": f"tilt/{label}"}))
            heading = np.degrees(out.error.heading_rad)
            series.append((t, heading, {"color": color, "ls": ":", "gid": f"heading/{label}"}))
        envelope = predicted_envelope(out)
        if envelope is not None:
            ax.fill_between(clock.seconds(envelope[0]), 0.0, envelope[1], color=color, alpha=0.15, lw=0)
    _draw(ax, BINS, series)
    _shade_events(ax, result, clock.t0_ns)
    ax.set_title(f"drift against {against}")
    ax.set_xlabel("time since the first sample (s)")
    ax.set_ylabel("error (deg)")
    # One entry per run (its colour), then what the line styles mean.
    handles, labels = ax.get_legend_handles_labels()
    for style, name in (("-", "total"), ("--", "tilt"), (":", "heading")):
        handles.append(Line2D([], [], color="0.3", ls=style))
        labels.append(name)
    ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _euler(axes: list[Axes], result: PipelineResult, clock: _Clock) -> None:
    def angles(out: RunOutput) -> NDArray[np.float64]:
        return np.degrees(euler_rpy_rad(out.trajectory))

    runs = result.runs
    rpys = in_order(angles, runs, threads(), "imuprop-figure")  # numpy: on threads
    series: list[tuple[str, str, NDArray[np.int64], NDArray[np.float64]]] = [
        (o.trajectory.label, hex_color(run_color(i)), o.trajectory.t_ns, rpy)
        for i, (o, rpy) in enumerate(zip(runs, rpys, strict=True))
    ]
    widths = [_width(i, len(series)) for i in range(len(series))]
    if result.reference_wxyz is not None:
        ok = np.isfinite(result.reference_wxyz).all(axis=1)
        rpy = np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(result.reference_wxyz[ok])))
        # Under the runs, wide and faint: a run that follows it stays visible on top.
        series.append(("reference", hex_color(REFERENCE_ON_LIGHT), result.stream.t_ns[ok], rpy))
        widths.append(max(widths, default=1.0) + 3.0)
    for k, (ax, angle) in enumerate(zip(axes, _ANGLES, strict=True)):
        lines: list[Series] = []
        for j, (label, color, t_ns, rpy_deg) in enumerate(series):
            t, values = break_wraps(t_ns, rpy_deg[:, k])
            faint = {"alpha": 0.3, "zorder": 1} if label == "reference" else {"zorder": 2 + j}
            style = {"color": color, "lw": widths[j], "label": label, "gid": f"{angle}/{label}", **faint}
            lines.append((clock.seconds(t), values, style))
        _draw(ax, BINS // 3, lines)
        ax.set_title(f"{angle} (ZYX)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{angle} (deg)")
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _omega(axes: list[Axes], result: PipelineResult, clock: _Clock) -> None:
    t = clock.seconds(result.stream.t_ns)
    for k, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        _draw(
            ax,
            BINS // 3,
            [(t, result.stream.omega_b[:, k], {"color": hex_color(AXIS_COLORS[k]), "gid": f"omega/{axis}"})],
        )
        ax.set_title(f"ω_b {axis} as recorded")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"ω {axis} (rad/s)")


def _unseen(done: int, rows: int) -> None:
    """No one to tell of the rows drawn."""


def figure(result: PipelineResult, drawn: Callable[[int, int], None] = _unseen) -> Figure:
    """The figure of ``result`` (module docstring), not yet saved; its lines carry ``gid`` names.

    ``drift/<run>``, ``tilt/<run>``, ``heading/<run>`` (degrees), ``<angle>/<run>``
    and ``<angle>/reference`` (degrees, NaN at wraps), ``omega/<axis>`` (rad/s);
    x in seconds since the stream's first sample. ``drawn`` is called with
    (rows drawn, rows) after each row of panels.
    """
    from matplotlib import rc_context
    from matplotlib.figure import Figure

    t_ns = result.stream.t_ns
    clock = _Clock(int(t_ns[0]) if t_ns.size else 0)
    has_drift = any(o.error_deg is not None for o in result.runs)
    with rc_context(_STYLE):
        rows = 3 if has_drift else 2
        fig = Figure(figsize=(WIDTH_IN, 9.5 if has_drift else 6.5), layout="constrained")
        grid = fig.add_gridspec(rows, 3)
        row = 0
        if has_drift:
            _drift(fig.add_subplot(grid[0, :]), result, clock)
            row = 1
            drawn(row, rows)
        _euler([fig.add_subplot(grid[row, k]) for k in range(3)], result, clock)
        drawn(row + 1, rows)
        _omega([fig.add_subplot(grid[row + 1, k]) for k in range(3)], result, clock)
        drawn(rows, rows)
        fig.suptitle(Path(result.stream.source).name or str(result.stream.source))
    return fig


#: Shares of a figure's bar its saving stands for, where a row of panels drawn stands for one.
SAVE_SHARES = 2


def write(path: Path, result: PipelineResult, bar: Progress) -> list[Path]:
    """Save :func:`figure` of ``result`` to ``path`` (``.png``, ``.pdf`` or ``.svg``, by suffix); one figure.

    ``bar`` is advanced by a share for each row of panels drawn, and by the last
    :data:`SAVE_SHARES` shares once the figure is saved (rendering it, in one
    piece: for 10⁶ samples about 1.8 s, where a row takes 0.7–1 s).
    """

    def drawn(done: int, rows: int) -> None:
        bar.advance_to(bar.total * done // (rows + SAVE_SHARES))

    fig = figure(result, drawn)
    options: dict[str, Any] = {"dpi": DPI} if path.suffix.lower() == ".png" else {}
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lower()[1:], **options)
    bar.advance_to(bar.total)
    return [path]


__all__ = [
    "BINS",
    "SAVE_SHARES",
    "SUFFIXES",
    "SWINGS",
    "TALL",
    "Reduced",
    "figure",
    "m4_rows",
    "predicted_envelope",
    "reduce_series",
    "write",
]
