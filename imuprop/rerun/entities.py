"""The entity groups of a recording, each logged by one function.

Entities (``<run>`` is the run's entity name, see :func:`imuprop.rerun.layout.run_names`;
run i is drawn in :func:`imuprop.palette.run_color` ``(i)`` everywhere):

* ``world/<run>``: a box and its axes, rotated per sample by the run's q_ib
  (``Transform3D`` quaternions, scalar last as Rerun expects, float32);
* ``world/reference``: the reference the same way (a labelled wireframe box), at the
  stream's sample times where the reference covers them;
* ``plots/euler/<angle>/<run>``, ``plots/euler/<angle>/reference`` for ``roll``,
  ``pitch`` and ``yaw``: the angle in degrees, ZYX, at the orientation rows, with a
  NaN row (a break in the line) where it wraps across ±180°;
* ``plots/gyro``: ω_b per axis in rad/s as recorded (before bias subtraction);
* ``plots/numerical/<run>``: ‖q‖ − 1, or ‖RᵀR − I‖_F and det R − 1, per sample, as
  orders of magnitude above machine epsilon (:func:`imuprop.rerun.layout.eps_orders`;
  never decimated; absent for the Euler method);
* ``plots/drift/<run>``: geodesic error in degrees against what the report names;
* ``plots/drift/<run>/events``: one marker per event, on the drift curve;
* ``events``: one text-log row per report event, at its start time;
* ``legend/<entry>``: the colour key, one swatch and label per run, the reference
  and the ω axes (the plots show no legend of their own, so none covers a line).

Every temporal row is on two timelines: ``stamp`` (the log's own int64 ns stamps, a
Rerun timestamp) and ``elapsed`` (time since the stream's first sample, a duration).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from imuprop import so3
from imuprop.columns import break_wraps, euler_rpy_rad, numerical_columns
from imuprop.model import Event, GyroStream, Trajectory
from imuprop.palette import AXIS_COLORS, REFERENCE_ON_DARK, Color, run_color, tint
from imuprop.rerun.layout import EULER_ANGLES, REFERENCE, TIMELINE_ELAPSED, TIMELINE_STAMP, eps_orders

# Half sizes (m, arbitrary scale) of the body drawn for each run: a flat board,
# long along x, so that roll, pitch and yaw are all visible.
_BOX_HALF_SIZES = (0.5, 0.3, 0.08)
_AXIS_LENGTH = 0.8
_LINE_WIDTH = 1.5
_WIDTH_STEP = 2.0
_EVENT_LEVELS = {
    "gap": "WARN",
    "duplicate": "WARN",
    "backwards": "WARN",
    "nonfinite": "WARN",
    "saturation": "WARN",
    "units": "INFO",
    "gimbal_lock": "WARN",
    "truncated": "ERROR",
    "corrupt": "ERROR",
    "dropout": "WARN",
    "notice": "INFO",
}
NUMERICAL_NAMES = {"norm_error": "|q| - 1", "orthogonality_error": "|R^T R - I|_F", "det_error": "det R - 1"}
"""How each numerical-drift column is named in the plot (the viewer's font has no ‖ or ᵀ)."""
OMEGA_NAMES = ("ω x", "ω y", "ω z")


def time_columns(t_ns: NDArray[np.int64], t0_ns: int) -> list[rr.TimeColumn]:
    """The ``stamp`` and ``elapsed`` time columns of rows at ``t_ns`` (int64 ns)."""
    return [
        rr.TimeColumn(TIMELINE_STAMP, timestamp=t_ns.astype("datetime64[ns]")),
        rr.TimeColumn(TIMELINE_ELAPSED, duration=(t_ns - np.int64(t0_ns)).astype("timedelta64[ns]")),
    ]


def _log_body(
    rec: rr.RecordingStream,
    path: str,
    t_ns: NDArray[np.int64],
    quat_wxyz: NDArray[np.float64],
    *,
    t0_ns: int,
    color: Color,
    label: str | None = None,
) -> None:
    """A solid box in ``color`` (a run), or a labelled wireframe (the reference, ``label`` given)."""
    wireframe = label is not None
    rec.log(
        path,
        rr.Boxes3D(
            # The reference's wireframe is drawn a little larger so that it shows
            # around a run's solid body when the two agree.
            half_sizes=[tuple(h * (1.15 if wireframe else 1.0) for h in _BOX_HALF_SIZES)],
            colors=[color],
            fill_mode="MajorWireframe" if wireframe else "Solid",
            labels=[label] if label is not None else None,
            show_labels=wireframe,
        ),
        rr.TransformAxes3D(_AXIS_LENGTH * (1.25 if wireframe else 1.0)),
        static=True,
    )
    if t_ns.size == 0:
        return
    # Rerun stores quaternions as float32 xyzw; the state is sent as is (not
    # re-normalised), so a run's norm drift is what the viewer receives.
    xyzw = np.ascontiguousarray(so3.wxyz_to_xyzw(quat_wxyz), dtype=np.float32)
    rec.send_columns(path, indexes=time_columns(t_ns, t0_ns), columns=rr.Transform3D.columns(quaternion=xyzw))


def _log_series(
    rec: rr.RecordingStream,
    path: str,
    t_ns: NDArray[np.int64],
    values: NDArray[np.float64],
    *,
    t0_ns: int,
    names: Sequence[str],
    colors: Sequence[Color],
    below: int = 0,
) -> None:
    """Series in their colours; ``below`` series drawn over them widen them, so that equal curves all show.

    A second series of one entity (det R − 1 beside ‖RᵀR − I‖_F) is drawn a step
    thinner, so that it never hides the first.
    """
    width = _LINE_WIDTH + _WIDTH_STEP * below
    widths = [max(width - _WIDTH_STEP * k, _LINE_WIDTH) for k in range(len(names))]
    rec.log(path, rr.SeriesLines(names=list(names), colors=list(colors), widths=widths), static=True)
    if t_ns.size:
        rec.send_columns(path, indexes=time_columns(t_ns, t0_ns), columns=rr.Scalars.columns(scalars=values))


def _log_euler(
    rec: rr.RecordingStream, name: str, label: str, t_ns: NDArray[np.int64], rpy_deg: NDArray[np.float64], **style: Any
) -> None:
    """``plots/euler/<angle>/<name>`` for roll, pitch and yaw: one series each, broken where it wraps."""
    for k, angle in enumerate(EULER_ANGLES):
        t, values = break_wraps(t_ns, rpy_deg[:, k])
        _log_series(rec, f"plots/euler/{angle}/{name}", t, values, names=[label], **style)


def log_gyro(rec: rr.RecordingStream, stream: GyroStream, *, t0_ns: int) -> None:
    """``plots/gyro``: ω_b ``(N, 3)`` rad/s at every sample, as recorded."""
    _log_series(
        rec, "plots/gyro", stream.t_ns, stream.omega_b, t0_ns=t0_ns, names=list(OMEGA_NAMES), colors=AXIS_COLORS
    )


def log_reference(
    rec: rr.RecordingStream,
    t_ns: NDArray[np.int64],
    reference_wxyz: NDArray[np.float64],
    keep: NDArray[np.int64],
    *,
    t0_ns: int,
    below: int = 0,
) -> int:
    """``world/reference`` and ``plots/euler/<angle>/reference`` at the kept samples the reference covers.

    Args:
        rec: the recording stream.
        t_ns: ``(N,)`` the stream's stamps, int64 ns.
        reference_wxyz: ``(N, 4)`` the reference at those stamps, NaN where it has none.
        keep: the decimated sample indices (:func:`imuprop.rerun.layout.decimation`).
        t0_ns: the stream's first stamp.
        below: how many series the viewer draws over the reference's (its line widens by as many steps).

    Returns:
        The number of transform rows written.
    """
    ok: NDArray[np.bool_] = np.asarray(np.isfinite(reference_wxyz).all(axis=1))
    ref_keep = keep[ok[keep]]
    t_ref, q_ref = t_ns[ref_keep], reference_wxyz[ref_keep]
    _log_body(rec, f"world/{REFERENCE}", t_ref, q_ref, t0_ns=t0_ns, color=REFERENCE_ON_DARK, label=REFERENCE)
    rpy = np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(q_ref)))
    _log_euler(rec, REFERENCE, REFERENCE, t_ref, rpy, t0_ns=t0_ns, colors=[REFERENCE_ON_DARK], below=below)
    return int(ref_keep.size)


def log_orientation(
    rec: rr.RecordingStream,
    name: str,
    traj: Trajectory,
    keep: NDArray[np.int64],
    *,
    t0_ns: int,
    color: Color,
    below: int = 0,
) -> int:
    """``world/<run>`` and ``plots/euler/<angle>/<run>`` at the kept samples; returns the transform rows written."""
    _log_body(rec, f"world/{name}", traj.t_ns[keep], traj.quat_wxyz[keep], t0_ns=t0_ns, color=color)
    # The Euler method's own angles, as the CSV writes them.
    _log_euler(
        rec,
        name,
        traj.label,
        traj.t_ns[keep],
        np.degrees(euler_rpy_rad(traj)[keep]),
        t0_ns=t0_ns,
        colors=[color],
        below=below,
    )
    return int(keep.size)


def log_numerical(
    rec: rr.RecordingStream, name: str, traj: Trajectory, *, t0_ns: int, color: Color, below: int = 0
) -> None:
    """``plots/numerical/<run>``: the state's departure from its manifold, every sample (none for Euler).

    The first quantity is drawn in the run's colour, a second (det R − 1) in a tint of it.
    """
    numerical = numerical_columns(traj)
    if not numerical:
        return
    _log_series(
        rec,
        f"plots/numerical/{name}",
        traj.t_ns,
        eps_orders(np.stack(list(numerical.values()), axis=1)),
        t0_ns=t0_ns,
        names=[f"{traj.label} {NUMERICAL_NAMES[key]}" for key in numerical],
        colors=[color, tint(color)][: len(numerical)],
        below=below,
    )


def log_legend(rec: rr.RecordingStream, labels: Sequence[str], *, reference: bool) -> list[str]:
    """``legend/<i>``: the colour key, left to right (2 units apart): the runs, the reference, ω x, y, z.

    Returns:
        The entries' labels, in order.
    """
    entries = [(label, run_color(i)) for i, label in enumerate(labels)]
    if reference:
        entries.append((REFERENCE, REFERENCE_ON_DARK))
    entries += list(zip(OMEGA_NAMES, AXIS_COLORS, strict=True))
    for row, (label, color) in enumerate(entries):
        rec.log(
            f"legend/{row}",
            rr.Points2D([(2.0 * row, 0.0)], radii=[0.12], colors=[color], labels=[label], show_labels=True),
            static=True,
        )
    return [label for label, _ in entries]


def log_drift(
    rec: rr.RecordingStream,
    name: str,
    traj: Trajectory,
    error_deg: NDArray[np.float64],
    events: Sequence[Event],
    *,
    against: str,
    t0_ns: int,
    color: Color,
    below: int = 0,
) -> int:
    """``plots/drift/<run>`` where the error is finite, and the run's events on it.

    Args:
        rec: the recording stream.
        name: the run's entity name.
        traj: the run's trajectory.
        error_deg: ``(N,)`` its geodesic error in degrees, NaN where undefined.
        events: the events shown as markers on the drift curve.
        against: what the error is measured against, for the series name.
        t0_ns: the stream's first stamp.
        color: the run's colour.
        below: how many series the viewer draws over this one.

    Returns:
        The number of drift samples written.
    """
    ok = np.isfinite(error_deg)
    path = f"plots/drift/{name}"
    t_ok, error_ok = traj.t_ns[ok], error_deg[ok]
    _log_series(
        rec, path, t_ok, error_ok, t0_ns=t0_ns, names=[f"{traj.label} vs {against}"], colors=[color], below=below
    )
    _log_event_markers(rec, f"{path}/events", events, t_ns=t_ok, error_deg=error_ok, t0_ns=t0_ns, color=color)
    return int(np.count_nonzero(ok))


def _log_event_markers(
    rec: rr.RecordingStream,
    path: str,
    events: Sequence[Event],
    *,
    t_ns: NDArray[np.int64],
    error_deg: NDArray[np.float64],
    t0_ns: int,
    color: Color,
) -> None:
    if not events or t_ns.size == 0:
        return
    ev_t = np.array([e.t0_ns for e in events], dtype=np.int64)
    # The marker sits on the drift curve at the event's start (held at the ends).
    y = np.interp((ev_t - t0_ns).astype(np.float64), (t_ns - t0_ns).astype(np.float64), error_deg)
    rec.log(
        path, rr.SeriesPoints(names=["events"], colors=[color], markers=["diamond"], marker_sizes=[7.0]), static=True
    )
    rec.send_columns(path, indexes=time_columns(ev_t, t0_ns), columns=rr.Scalars.columns(scalars=y))


_CONTINUED = "    "


_ROW_CHARS = 150


def event_lines(event: Event, label: str | None = None) -> list[str]:
    """An event as text-log rows short enough to read whole in a window-wide view.

    The first row is ``kind [run] for S s: detail``; a detail longer than a row
    continues on indented rows, broken between its clauses (after ``;`` or ``:``).
    """
    span = (event.t1_ns - event.t0_ns) / 1e9
    who = f" [{label}]" if label else ""
    clauses = re.split(r"(?<=[;:]) ", f"{event.kind}{who} for {span:.6g} s: {event.detail}")
    rows = [clauses[0]]
    for clause in clauses[1:]:
        if len(rows[-1]) + 1 + len(clause) <= _ROW_CHARS:
            rows[-1] += " " + clause
        else:
            rows.append(_CONTINUED + clause)
    return rows


def log_events(rec: rr.RecordingStream, events: Sequence[Event], *, t0_ns: int, owners: Sequence[str | None]) -> int:
    """``events``: each event's rows (:func:`event_lines`) at its start, levelled by kind.

    Args:
        rec: the recording stream.
        events: the report's events.
        t0_ns: the stream's first stamp.
        owners: per event, the label of the run it belongs to, or ``None`` for the stream's.

    Returns:
        The number of events logged.
    """
    if not events:
        return 0
    rows = [(e, line) for e, owner in zip(events, owners, strict=True) for line in event_lines(e, owner)]
    rec.send_columns(
        "events",
        indexes=time_columns(np.array([e.t0_ns for e, _ in rows], dtype=np.int64), t0_ns),
        columns=rr.TextLog.columns(
            text=[line for _, line in rows], level=[_EVENT_LEVELS.get(e.kind, "INFO") for e, _ in rows]
        ),
    )
    return len(events)


__all__ = [
    "NUMERICAL_NAMES",
    "OMEGA_NAMES",
    "event_lines",
    "log_drift",
    "log_events",
    "log_gyro",
    "log_legend",
    "log_numerical",
    "log_orientation",
    "log_reference",
    "time_columns",
]
