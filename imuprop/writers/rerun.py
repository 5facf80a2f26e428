"""Rerun recordings (``.rrd``) of a pipeline result: orientation in 3D, drift, Euler angles, ω, events.

One command run is one recording, application id ``imuprop``, with two timelines:

* ``stamp``: the log's own nanosecond stamps (a Rerun timestamp, exact int64 ns);
* ``elapsed``: time since the stream's first sample (a Rerun duration).

Entities (``<run>`` is the run label with ``/`` replaced by ``_``, e.g. ``quat_exp_linear``):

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

Only orientation rows — the 3D transforms and the Euler-angle plots, which show
the same rows so that the 3D view and the angles agree while scrubbing — are
decimated, and only above :data:`MAX_TRANSFORMS` samples: every k-th sample is kept
with k = ⌈N / MAX_TRANSFORMS⌉, plus the last sample. ω, drift and events are never
decimated. (10⁶ samples at 1 kHz keep 100 Hz of orientation.)

This module and :mod:`imuprop.render` are the only ones that import rerun-sdk.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import sys
import uuid
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

# The SDK's own warnings would follow imuprop's one-line errors; a RUST_LOG the user set still wins.
# It must be set before the SDK is imported, which starts its logger.
os.environ.setdefault("RUST_LOG", "error")

import rerun as rr
import rerun.blueprint as rrb

from imuprop import so3
from imuprop.columns import euler_rpy_rad, numerical_columns
from imuprop.errors import OutputError
from imuprop.model import Event
from imuprop.writers import check_output

if TYPE_CHECKING:
    from imuprop.pipeline import PipelineResult

APPLICATION_ID = "imuprop"
TIMELINE_STAMP = "stamp"
TIMELINE_ELAPSED = "elapsed"
MAX_TRANSFORMS = 100_000
"""Per entity, the number of orientation rows (3D transforms, Euler plots) above which they are decimated."""

REFERENCE = "reference"

# Half sizes (m, arbitrary scale) of the body drawn for each run: a flat board,
# long along x, so that roll, pitch and yaw are all visible.
_BOX_HALF_SIZES = (0.5, 0.3, 0.08)
_AXIS_LENGTH = 0.8
_RUN_COLORS = ((230, 120, 40), (60, 160, 230), (120, 200, 80), (200, 90, 200), (230, 200, 60), (90, 210, 200))
_REFERENCE_COLOR = (220, 220, 220)
_AXIS_COLORS = ((230, 80, 80), (80, 200, 80), (90, 130, 240))
# A fixed camera: the default one re-frames the scene as the body turns, which
# would hide the rotation it is meant to show.
_EYE = rrb.EyeControls3D(kind="Orbital", position=(1.8, -2.2, 1.3), look_target=(0.0, 0.0, 0.0), eye_up=(0.0, 0.0, 1.0))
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
}


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording holds, as written: entity paths and their row counts.

    Attributes:
        runs: entity name of each run, in the result's order (``quat_exp_linear``).
        transform_rows: ``world/...`` entity path → number of transform rows written
            (the ``plots/euler/...`` entities have the same counts).
        stride: the decimation step k of the orientation rows (1: none).
        drift_rows: ``plots/drift/<run>`` → number of drift samples written.
        event_rows: number of rows in the ``events`` text log.
    """

    runs: tuple[str, ...]
    transform_rows: dict[str, int] = field(default_factory=dict)
    stride: int = 1
    drift_rows: dict[str, int] = field(default_factory=dict)
    event_rows: int = 0


def entity_name(label: str) -> str:
    """A run label (``quat/exp/linear``) as one entity path part (``quat_exp_linear``)."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def run_names(labels: Sequence[str]) -> tuple[str, ...]:
    """Entity names for runs, made unique (``_2``, ``_3`` …) when labels repeat."""
    out: list[str] = []
    for label in labels:
        base = entity_name(label)
        name, k = base, 1
        while name in out or name == REFERENCE:
            k += 1
            name = f"{base}_{k}"
        out.append(name)
    return tuple(out)


def decimation(n: int, max_rows: int = MAX_TRANSFORMS) -> NDArray[np.int64]:
    """Indices of the orientation rows (3D transforms, Euler plots) kept out of ``n`` samples.

    All of them when ``n <= max_rows``; otherwise every k-th, k = ⌈n / max_rows⌉,
    and the last sample, so that the final orientation is always shown.

    Returns:
        ``(M,) int64`` increasing indices, M ≤ max_rows + 1.
    """
    if max_rows < 1:
        raise OutputError(f"rerun: expected at least 1 transform row per entity, found max_rows={max_rows}")
    if n <= max_rows:
        return np.arange(n, dtype=np.int64)
    stride = math.ceil(n / max_rows)
    idx = np.arange(0, n, stride, dtype=np.int64)
    if idx[-1] != n - 1:
        idx = np.append(idx, np.int64(n - 1))
    return idx


def _time_columns(t_ns: NDArray[np.int64], t0_ns: int) -> list[rr.TimeColumn]:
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
    color: tuple[int, int, int],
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
    rec.send_columns(path, indexes=_time_columns(t_ns, t0_ns), columns=rr.Transform3D.columns(quaternion=xyzw))


def _log_series(
    rec: rr.RecordingStream,
    path: str,
    t_ns: NDArray[np.int64],
    values: NDArray[np.float64],
    *,
    t0_ns: int,
    names: Sequence[str],
    colors: Sequence[tuple[int, int, int]],
) -> None:
    rec.log(path, rr.SeriesLines(names=list(names), colors=list(colors)), static=True)
    if t_ns.size:
        rec.send_columns(path, indexes=_time_columns(t_ns, t0_ns), columns=rr.Scalars.columns(scalars=values))


def _euler_deg(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.degrees(so3.quat_to_euler_zyx(so3.quat_normalize(quat_wxyz)))


def _event_text(event: Event, t0_ns: int) -> str:
    start = (event.t0_ns - t0_ns) / 1e9
    span = (event.t1_ns - event.t0_ns) / 1e9
    return f"{event.kind} at {start:.6f} s for {span:.6f} s: {event.detail}"


def _own_events(result: PipelineResult, index: int) -> list[Event]:
    """The report's events that concern run ``index``: all but other runs' own events."""
    others = [e for j, o in enumerate(result.runs) if j != index for e in o.trajectory.events]
    return [e for e in result.report.events if not any(e is o for o in others)]


def log_result(
    rec: rr.RecordingStream,
    result: PipelineResult,
    *,
    max_transforms: int = MAX_TRANSFORMS,
) -> RecordingLayout:
    """Log everything of ``result`` into an open recording stream.

    Args:
        rec: the recording stream (its sink already set).
        result: what :func:`imuprop.pipeline.run` returned.
        max_transforms: decimation threshold of the orientation rows, per entity.

    Returns:
        The layout written (entity names and row counts).
    """
    stream = result.stream
    t_ns = stream.t_ns
    n = t_ns.size
    t0_ns = int(t_ns[0]) if n else 0
    names = run_names([o.trajectory.label for o in result.runs])
    keep = decimation(n, max_transforms)
    stride = int(keep[1] - keep[0]) if keep.size > 1 else 1
    transform_rows: dict[str, int] = {}
    drift_rows: dict[str, int] = {}

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_series(
        rec,
        "plots/gyro",
        t_ns,
        stream.omega_b,
        t0_ns=t0_ns,
        names=["ω x (rad/s)", "ω y (rad/s)", "ω z (rad/s)"],
        colors=_AXIS_COLORS,
    )

    if result.reference_wxyz is not None:
        ok: NDArray[np.bool_] = np.asarray(np.isfinite(result.reference_wxyz).all(axis=1))
        ref_keep = keep[ok[keep]]
        _log_body(
            rec,
            f"world/{REFERENCE}",
            t_ns[ref_keep],
            result.reference_wxyz[ref_keep],
            t0_ns=t0_ns,
            color=_REFERENCE_COLOR,
            wireframe=True,
        )
        transform_rows[f"world/{REFERENCE}"] = int(ref_keep.size)
        _log_series(
            rec,
            f"plots/euler/{REFERENCE}",
            t_ns[ref_keep],
            _euler_deg(result.reference_wxyz[ref_keep]),
            t0_ns=t0_ns,
            names=["reference roll (deg)", "reference pitch (deg)", "reference yaw (deg)"],
            colors=_AXIS_COLORS,
        )

    for i, (name, out) in enumerate(zip(names, result.runs, strict=True)):
        traj = out.trajectory
        color = _RUN_COLORS[i % len(_RUN_COLORS)]
        _log_body(
            rec, f"world/{name}", traj.t_ns[keep], traj.quat_wxyz[keep], t0_ns=t0_ns, color=color, wireframe=False
        )
        transform_rows[f"world/{name}"] = int(keep.size)
        _log_series(
            rec,
            f"plots/euler/{name}",
            traj.t_ns[keep],
            np.degrees(euler_rpy_rad(traj)[keep]),  # the Euler method's own angles, as the CSV writes them
            t0_ns=t0_ns,
            names=[f"{traj.label} roll (deg)", f"{traj.label} pitch (deg)", f"{traj.label} yaw (deg)"],
            colors=_AXIS_COLORS,
        )
        numerical = numerical_columns(traj)
        if numerical:
            _log_series(
                rec,
                f"plots/numerical/{name}",
                traj.t_ns,
                np.stack(list(numerical.values()), axis=1),
                t0_ns=t0_ns,
                names=[f"{traj.label} {key}" for key in numerical],
                colors=_AXIS_COLORS[: len(numerical)],
            )
        if out.error_deg is None:
            continue
        against = out.result.drift.against if out.result.drift is not None else "reference"
        ok = np.isfinite(out.error_deg)
        drift_path = f"plots/drift/{name}"
        _log_series(
            rec,
            drift_path,
            traj.t_ns[ok],
            out.error_deg[ok],
            t0_ns=t0_ns,
            names=[f"{traj.label} vs {against} (deg)"],
            colors=[color],
        )
        drift_rows[drift_path] = int(np.count_nonzero(ok))
        _log_event_markers(
            rec,
            f"{drift_path}/events",
            _own_events(result, i),
            t_ns=traj.t_ns[ok],
            error_deg=out.error_deg[ok],
            t0_ns=t0_ns,
            color=color,
        )

    events = list(result.report.events)
    if events:
        ev_t = np.array([e.t0_ns for e in events], dtype=np.int64)
        rec.send_columns(
            "events",
            indexes=_time_columns(ev_t, t0_ns),
            columns=rr.TextLog.columns(
                text=[_event_text(e, t0_ns) for e in events],
                level=[_EVENT_LEVELS.get(e.kind, "INFO") for e in events],
            ),
        )
    return RecordingLayout(names, transform_rows, stride, drift_rows, len(events))


def _log_event_markers(
    rec: rr.RecordingStream,
    path: str,
    events: Sequence[Event],
    *,
    t_ns: NDArray[np.int64],
    error_deg: NDArray[np.float64],
    t0_ns: int,
    color: tuple[int, int, int],
) -> None:
    if not events or t_ns.size == 0:
        return
    ev_t = np.array([e.t0_ns for e in events], dtype=np.int64)
    # The marker sits on the drift curve at the event's start (held at the ends).
    y = np.interp((ev_t - t0_ns).astype(np.float64), (t_ns - t0_ns).astype(np.float64), error_deg)
    rec.log(
        path, rr.SeriesPoints(names=["events"], colors=[color], markers=["diamond"], marker_sizes=[6.0]), static=True
    )
    rec.send_columns(path, indexes=_time_columns(ev_t, t0_ns), columns=rr.Scalars.columns(scalars=y))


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
    plots += [
        rrb.TextLogView(origin="events", name="events"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Grid(*views, name="orientation"),
            rrb.Vertical(*plots, name="plots"),
            column_shares=[3, 2],
            name=title,
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=TIMELINE_ELAPSED, play_state="paused", state="collapsed"),
    )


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
) -> RecordingLayout:
    """Write ``result`` to an ``.rrd`` file, blueprint included.

    Raises:
        OutputError: the folder is missing or the file cannot be written.
    """
    path = check_output(path, suffixes=(".rrd",), option="the recording")
    rec = new_recording(result, recording_id)
    try:
        rec.save(path, default_blueprint=blueprint(result))
        layout = log_result(rec, result, max_transforms=max_transforms)
        rec.flush()
    except RuntimeError as exc:  # the SDK reports sink failures (no space, unwritable file) this way
        raise OutputError(f"{path}: cannot write the recording: {' '.join(str(exc).split())}") from None
    finally:
        # Closing the sink writes the file's footer (its chunk manifest).
        rec.disconnect()
    return layout


def write(path: Path, result: PipelineResult) -> list[Path]:
    """Writer-registry entry for ``.rrd``: the whole result as one Rerun recording; returns ``[path]``."""
    save(path, result)
    return [Path(path)]


def display_available() -> bool:
    """Whether a native viewer window can open here (a desktop OS, or X11/Wayland on Linux)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_executable() -> str:
    """Path of the ``rerun`` viewer binary shipped with rerun-sdk (``$RERUN_CLI_PATH`` wins).

    Raises:
        OutputError: when no viewer binary is found.
    """
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return override
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    exe = "rerun.exe" if sys.platform == "win32" else "rerun"
    if spec is not None and spec.submodule_search_locations:
        candidate = Path(next(iter(spec.submodule_search_locations))) / exe
        if candidate.is_file():
            return str(candidate)
    found = shutil.which("rerun")
    if found is None:
        raise OutputError(
            "rerun viewer: expected the `rerun` binary of rerun-sdk 0.41, found none (pip install rerun-sdk)"
        )
    return found


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def viewer_env() -> dict[str, str]:
    """Environment for a viewer process started by imuprop."""
    env = dict(os.environ)
    env.setdefault("RERUN_APP_ONLY", "true")  # no first-run analytics banner on our output
    return env


@dataclass(frozen=True)
class SpawnedViewer:
    """A viewer process :func:`spawn` started: it listens on 127.0.0.1:``port``."""

    port: int
    pid: int


def spawn(result: PipelineResult, *, max_transforms: int = MAX_TRANSFORMS, timeout_s: float = 20.0) -> SpawnedViewer:
    """Open a native viewer (listening on 127.0.0.1 only) and stream ``result`` to it.

    The viewer keeps running after imuprop exits (it has a session of its own).

    Returns:
        The viewer's port and process id.

    Raises:
        OutputError: no display, or the viewer did not start.
    """
    if not display_available():
        raise OutputError(
            "rerun viewer: expected a display ($DISPLAY or $WAYLAND_DISPLAY), found none; "
            "use --save FILE.rrd and open it with `rerun FILE.rrd` where there is one"
        )
    port = free_port()
    cmd = [rerun_executable(), "--bind", "127.0.0.1", "--port", str(port), "--expect-data-soon"]
    proc = subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=viewer_env(),
        start_new_session=True,
    )
    wait_for_port(port, proc, timeout_s)
    rec = new_recording(result)
    try:
        rec.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy", default_blueprint=blueprint(result))
        log_result(rec, result, max_transforms=max_transforms)
        rec.flush()
    finally:
        rec.disconnect()
    return SpawnedViewer(port, proc.pid)


def wait_for_port(port: int, proc: subprocess.Popen[Any], timeout_s: float) -> None:
    """Block until ``proc`` accepts TCP connections on 127.0.0.1:``port``.

    Raises:
        OutputError: the process exited, or the port stayed closed for ``timeout_s``.
    """
    import time

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        code = proc.poll()
        if code is not None:
            raise OutputError(f"rerun viewer: expected it to start on port {port}, found it exited with status {code}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise OutputError(f"rerun viewer: expected it to listen on 127.0.0.1:{port} within {timeout_s:g} s, found nothing")


def default_save_path(result: PipelineResult, folder: Path | None = None) -> Path:
    """Where ``imuprop view`` saves the recording when there is no display.

    ``<log name>.rrd`` in ``folder`` (default: the current one), or
    ``<log name>-N.rrd`` with the first N that names no existing file: a
    default never overwrites anything.
    """
    name = Path(result.stream.source).name or "imuprop"
    stem = Path(name).stem or name
    base = folder or Path.cwd()
    path = base / f"{stem}.rrd"
    n = 1
    while path.exists():
        path = base / f"{stem}-{n}.rrd"
        n += 1
    return path


@dataclass(frozen=True)
class ViewOutcome:
    """What :func:`view` did, for the command line to report.

    Attributes:
        saved: the ``.rrd`` file written, if any.
        port: the port of the viewer spawned, if any.
        screenshot: the PNG written, if any.
        messages: one line each, for the user.
    """

    saved: Path | None
    port: int | None
    screenshot: Path | None
    messages: tuple[str, ...]


def check_view_outputs(
    save_to: Path | None = None,
    screenshot: Path | None = None,
    *,
    spawn_viewer: bool | None = None,
) -> None:
    """Refuse, before any work is done, what :func:`view` could not deliver.

    Raises:
        OutputError: a wrong suffix, a missing folder, or ``spawn_viewer=True`` without a display.
    """
    for given, suffix, option in ((save_to, ".rrd", "--save"), (screenshot, ".png", "--screenshot")):
        if given is not None:
            check_output(given, suffixes=(suffix,), option=option)
    if spawn_viewer and not display_available():
        raise OutputError(
            "rerun viewer: expected a display ($DISPLAY or $WAYLAND_DISPLAY), found none; "
            "use --save FILE.rrd and open it with `rerun FILE.rrd` where there is one"
        )


def view(
    result: PipelineResult,
    *,
    save_to: Path | None = None,
    spawn_viewer: bool | None = None,
    screenshot: Path | None = None,
    at_s: float | None = None,
    max_transforms: int = MAX_TRANSFORMS,
    folder: Path | None = None,
) -> ViewOutcome:
    """``imuprop view``: save, spawn a viewer and/or render a screenshot of one recording.

    Args:
        result: what :func:`imuprop.pipeline.run` returned.
        save_to: write the recording to this ``.rrd`` file.
        spawn_viewer: ``True`` opens a viewer (an error without a display), ``False``
            never does, ``None`` opens one when there is a display and nothing else
            was asked for.
        screenshot: render the recording headless to this PNG (see :mod:`imuprop.render`).
        at_s: time of the screenshot in seconds since the first sample (default: the end).
        max_transforms: decimation threshold of the orientation rows.
        folder: where the recording goes when nothing else was asked for and there is
            no display (default: the current folder).
    """
    check_view_outputs(save_to, screenshot, spawn_viewer=spawn_viewer)
    messages: list[str] = []
    saved: Path | None = None
    if save_to is not None:
        save_to = Path(save_to)
        save(save_to, result, max_transforms=max_transforms)
        saved = save_to
        messages.append(f"wrote {save_to}")
    shot: Path | None = None
    if screenshot is not None:
        from imuprop.render import screenshot as render_screenshot

        shot = Path(screenshot)
        if saved is not None:
            render_screenshot(saved, shot, at_s=at_s)
        else:
            import tempfile

            with tempfile.TemporaryDirectory(prefix="imuprop-") as tmp:
                rrd = Path(tmp) / f"{Path(result.stream.source).stem or 'imuprop'}.rrd"
                save(rrd, result, max_transforms=max_transforms)
                render_screenshot(rrd, shot, at_s=at_s)
        messages.append(f"wrote {shot}")
    want_spawn = spawn_viewer
    if want_spawn is None:
        want_spawn = saved is None and shot is None and display_available()
    port: int | None = None
    if want_spawn:
        port = spawn(result, max_transforms=max_transforms).port
        messages.append(f"streamed the recording to a Rerun viewer on 127.0.0.1:{port}")
    elif saved is None and shot is None:
        saved = default_save_path(result, folder)
        save(saved, result, max_transforms=max_transforms)
        messages.append(f"no display found: wrote {saved}; open it with `rerun {saved}` where there is a display")
    return ViewOutcome(saved, port, shot, tuple(messages))
