"""The entity groups of a recording, each logged by one function.

Entities (``<run>`` is the run's entity name, see :func:`imuprop.rerun.layout.run_names`):

* ``world/<run>``: a box and its axes, rotated per sample by the run's q_ib
  (``Transform3D`` quaternions, scalar last as Rerun expects, float32);
* ``world/reference``: the reference the same way (a wireframe box), at the stream's
  sample times where the reference covers them;
* ``plots/euler/<run>``, ``plots/euler/reference``: (roll, pitch, yaw) in degrees, ZYX;
* ``plots/gyro``: ω_b per axis in rad/s as recorded (before bias subtraction);
* ``plots/numerical/<run>``: ‖q‖ − 1, or ‖RᵀR − I‖_F and det R − 1, per sample
  (never decimated; absent for the Euler method);
* ``plots/drift/<run>``: geodesic error in degrees against what the report names;
* ``plots/drift/<run>/events``: one marker per event, on the drift curve;
* ``events``: one text-log row per report event, at its start time.

Every row is on two timelines: ``stamp`` (the log's own int64 ns stamps, a Rerun
timestamp) and ``elapsed`` (time since the stream's first sample, a duration).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from imuprop import so3
from imuprop.columns import euler_rpy_rad, numerical_columns
from imuprop.model import Event, GyroStream, Trajectory
from imuprop.rerun.layout import REFERENCE, TIMELINE_ELAPSED, TIMELINE_STAMP

Color = tuple[int, int, int]

# Half sizes (m, arbitrary scale) of the body drawn for each run: a flat board,
# long along x, so that roll, pitch and yaw are all visible.
_BOX_HALF_SIZES = (0.5, 0.3, 0.08)
_AXIS_LENGTH = 0.8
RUN_COLORS: tuple[Color, ...] = (
    (230, 120, 40),
    (60, 160, 230),
    (120, 200, 80),
    (200, 90, 200),
    (230, 200, 60),
    (90, 210, 200),
)
"""Colour of run i (cycled): its body, and its drift curve and event markers."""
_REFERENCE_COLOR = (220, 220, 220)
_AXIS_COLORS = ((230, 80, 80), (80, 200, 80), (90, 130, 240))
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
    wireframe: bool,
) -> None:
    rec.log(
        path,
        rr.Boxes3D(
            # The reference's wireframe is drawn a little larger so that it shows
            # around a run's solid body when the two agree.
            half_sizes=[tuple(h * (1.15 if wireframe else 1.0) for h in _BOX_HALF_SIZES)],
            colors=[color],
            fill_mode="MajorWireframe" if wireframe else "Solid",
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
) -> None:
    rec.log(path, rr.SeriesLines(names=list(names), colors=list(colors)), static=True)
    if t_ns.size:
        rec.send_columns(path, indexes=time_columns(t_ns, t0_ns), columns=rr.Scalars.columns(scalars=values))


def log_gyro(rec: rr.RecordingStream, stream: GyroStream, *, t0_ns: int) -> None:
    """``plots/gyro``: ω_b ``(N, 3)`` rad/s at every sample, as recorded."""
    _log_series(
        rec,
        "plots/gyro",
        stream.t_ns,
        stream.omega_b,
        t0_ns=t0_ns,
        names=["ω x (rad/s)", "ω y (rad/s)", "ω z (rad/s)"],
        colors=_AXIS_COLORS,
    )


def log_reference(
    rec: rr.RecordingStream,
    t_ns: NDArray[np.int64],
    reference_wxyz: NDArray[np.float64],
    keep: NDArray[np.int64],
    *,
    t0_ns: int,
) -> int:
    """``world/reference`` and ``plots/euler/reference`` at the kept samples the reference covers.

    Args:
        rec: the recording stream.
        t_ns: ``(N,)`` the stream's stamps, int64 ns.
        reference_wxyz: ``(N, 4)`` the reference at those stamps, NaN where it has none.
        keep: the decimated sample indices (:func:`imuprop.rerun.layout.decimation`).
        t0_ns: the stream's first stamp.

    Returns:
        The number of transform rows written.
    """
    ok: NDArray[np.bool_] = np.asarray(np.isfinite(reference_wxyz).all(axis=1))
    ref_keep = keep[ok[keep]]
    _log_body(
        rec,
        f"world/{REFERENCE}",
        t_ns[ref_keep],
        reference_wxyz[ref_keep],
        t0_ns=t0_ns,
        color=_REFERENCE_COLOR,
        wireframe=True,
    )
    _log_series(
        rec,
        f"plots/euler/{REFERENCE}",
        t_ns[ref_keep],
        np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(reference_wxyz[ref_keep]))),
        t0_ns=t0_ns,
        names=["reference roll (deg)", "reference pitch (deg)", "reference yaw (deg)"],
        colors=_AXIS_COLORS,
    )
    return int(ref_keep.size)


def log_orientation(
    rec: rr.RecordingStream, name: str, traj: Trajectory, keep: NDArray[np.int64], *, t0_ns: int, color: Color
) -> int:
    """``world/<run>`` and ``plots/euler/<run>`` at the kept samples; returns the transform rows written."""
    _log_body(rec, f"world/{name}", traj.t_ns[keep], traj.quat_wxyz[keep], t0_ns=t0_ns, color=color, wireframe=False)
    _log_series(
        rec,
        f"plots/euler/{name}",
        traj.t_ns[keep],
        np.degrees(euler_rpy_rad(traj)[keep]),  # the Euler method's own angles, as the CSV writes them
        t0_ns=t0_ns,
        names=[f"{traj.label} roll (deg)", f"{traj.label} pitch (deg)", f"{traj.label} yaw (deg)"],
        colors=_AXIS_COLORS,
    )
    return int(keep.size)


def log_numerical(rec: rr.RecordingStream, name: str, traj: Trajectory, *, t0_ns: int) -> None:
    """``plots/numerical/<run>``: the state's departure from its manifold, every sample (none for Euler)."""
    numerical = numerical_columns(traj)
    if not numerical:
        return
    _log_series(
        rec,
        f"plots/numerical/{name}",
        traj.t_ns,
        np.stack(list(numerical.values()), axis=1),
        t0_ns=t0_ns,
        names=[f"{traj.label} {key}" for key in numerical],
        colors=_AXIS_COLORS[: len(numerical)],
    )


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

    Returns:
        The number of drift samples written.
    """
    ok = np.isfinite(error_deg)
    path = f"plots/drift/{name}"
    t_ok, error_ok = traj.t_ns[ok], error_deg[ok]
    _log_series(rec, path, t_ok, error_ok, t0_ns=t0_ns, names=[f"{traj.label} vs {against} (deg)"], colors=[color])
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
        path, rr.SeriesPoints(names=["events"], colors=[color], markers=["diamond"], marker_sizes=[6.0]), static=True
    )
    rec.send_columns(path, indexes=time_columns(ev_t, t0_ns), columns=rr.Scalars.columns(scalars=y))


def _event_text(event: Event, t0_ns: int) -> str:
    start = (event.t0_ns - t0_ns) / 1e9
    span = (event.t1_ns - event.t0_ns) / 1e9
    return f"{event.kind} at {start:.6f} s for {span:.6f} s: {event.detail}"


def log_events(rec: rr.RecordingStream, events: Sequence[Event], *, t0_ns: int) -> int:
    """``events``: one text-log row per event at its start, levelled by kind; returns the rows written."""
    if not events:
        return 0
    ev_t = np.array([e.t0_ns for e in events], dtype=np.int64)
    rec.send_columns(
        "events",
        indexes=time_columns(ev_t, t0_ns),
        columns=rr.TextLog.columns(
            text=[_event_text(e, t0_ns) for e in events],
            level=[_EVENT_LEVELS.get(e.kind, "INFO") for e in events],
        ),
    )
    return len(events)


__all__ = [
    "RUN_COLORS",
    "log_drift",
    "log_events",
    "log_gyro",
    "log_numerical",
    "log_orientation",
    "log_reference",
    "time_columns",
]
