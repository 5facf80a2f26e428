"""The Rerun recording, read back with rerun's own reader and checked against the pipeline result."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
import rerun.blueprint as rrb
from hypothesis import given, settings
from hypothesis import strategies as st
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from imuprop import rerun as rrw
from imuprop import simulate as sim
from imuprop import so3
from imuprop.errors import ImuPropError, OutputError
from imuprop.model import Event, OrientationSeries
from imuprop.pipeline import PipelineResult, run
from imuprop.rerun import command as rerun_command

RUNS = ("quat/exp/linear", "quat/rk4/linear", "quat/forward/zoh")


@pytest.fixture(autouse=True)
def _private_dirs(private_home: Path) -> None:
    """Every test here runs with rerun's (and Mesa's) folders in tmp_path."""


def _gappy_result(runs: tuple[str, ...] = RUNS) -> PipelineResult:
    """A coning motion at 200 Hz with 60 samples removed (a 0.3 s gap), its truth as reference."""
    m = sim.motion("coning", rate_hz=200.0, duration_s=6.0)
    stream = sim.to_stream(m, source="/data/flight_07.csv")
    keep = np.r_[0:400, 460 : len(stream)]
    stream = stream.replace(t_ns=stream.t_ns[keep], omega_b=stream.omega_b[keep])
    return run(stream, runs=list(runs))


@pytest.fixture(scope="module")
def result() -> PipelineResult:
    return _gappy_result()


@pytest.fixture(scope="module")
def rrd(result: PipelineResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "flight.rrd"
    rrw.save(path, result)
    return path


def _chunks(path: Path, *, blueprint: bool = False) -> dict[str, list[pa.RecordBatch]]:
    """Record batches per entity path (no leading slash), temporal and static apart ('!static' suffix)."""
    reader = RrdReader(path)
    store = reader.blueprints()[0] if blueprint else None
    out: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    for chunk in reader.stream(store=store).to_chunks():
        key = chunk.entity_path.lstrip("/") + ("!static" if chunk.is_static else "")
        out[key].append(chunk.to_record_batch())
    return out


def _rows(batches: list[pa.RecordBatch], column: str, width: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(stamp int64 ns, values) of one component column over all chunks, sorted by stamp."""
    stamps, values = [], []
    for b in batches:
        if column not in b.schema.names:
            continue
        stamps.append(b.column("stamp").cast(pa.int64()).to_numpy())
        col = b.column(column)
        flat = col.flatten()
        if pa.types.is_fixed_size_list(flat.type):
            flat = flat.flatten()
        v = flat.to_numpy(zero_copy_only=False)
        values.append(v.reshape(len(col), -1) if width is None else v.reshape(len(col), width))
    t = np.concatenate(stamps)
    order = np.argsort(t, kind="stable")
    return t[order], np.concatenate(values)[order]


def _texts(batches: list[pa.RecordBatch], column: str) -> tuple[np.ndarray, list[str]]:
    stamps, texts = [], []
    for b in batches:
        stamps.append(b.column("stamp").cast(pa.int64()).to_numpy())
        texts += [row[0] for row in b.column(column).to_pylist()]
    t = np.concatenate(stamps)
    order = np.argsort(t, kind="stable")
    return t[order], [texts[i] for i in order]


def test_one_recording_of_application_imuprop(rrd: Path) -> None:
    reader = RrdReader(rrd)
    assert [r.application_id for r in reader.recordings()] == ["imuprop"]
    assert [b.application_id for b in reader.blueprints()] == ["imuprop"]


def test_entity_paths(rrd: Path, result: PipelineResult) -> None:
    names = ["quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh"]
    angles = ("roll", "pitch", "yaw")
    expected = {"plots/gyro", "world/reference", "events", *(f"plots/euler/{a}/reference" for a in angles)}
    for n in names:
        expected |= {f"plots/euler/{a}/{n}" for a in angles}
        expected |= {
            f"world/{n}",
            f"plots/drift/{n}",
            f"plots/drift/{n}/events",
            f"plots/numerical/{n}",
        }
    temporal = {k for k in _chunks(rrd) if not k.endswith("!static") and not k.startswith("__")}
    assert temporal == expected


def test_timelines_are_the_stamps_and_time_since_start(rrd: Path, result: PipelineResult) -> None:
    batches = _chunks(rrd)["plots/gyro"]
    t_ns = result.stream.t_ns
    for b in batches:
        assert b.schema.field("stamp").type == pa.timestamp("ns")
        assert b.schema.field("elapsed").type == pa.duration("ns")
        stamp = b.column("stamp").cast(pa.int64()).to_numpy()
        elapsed = b.column("elapsed").cast(pa.int64()).to_numpy()
        np.testing.assert_array_equal(elapsed, stamp - t_ns[0])
    t, omega = _rows(batches, "Scalars:scalars", 3)
    np.testing.assert_array_equal(t, t_ns)
    np.testing.assert_array_equal(omega, result.stream.omega_b)


def test_transform_rows_are_the_trajectory_quaternions_scalar_last(rrd: Path, result: PipelineResult) -> None:
    chunks = _chunks(rrd)
    for name, out in zip(("quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh"), result.runs, strict=True):
        t, xyzw = _rows(chunks[f"world/{name}"], "Transform3D:quaternion", 4)
        traj = out.trajectory
        assert len(t) == len(traj)
        np.testing.assert_array_equal(t, traj.t_ns)
        np.testing.assert_array_equal(xyzw, so3.wxyz_to_xyzw(traj.quat_wxyz).astype(np.float32))
        # Scalar last as Rerun (and scipy) read it: the same rotation matrices as our wxyz.
        r = Rotation.from_quat(xyzw.astype(np.float64)).as_matrix()
        np.testing.assert_allclose(r, so3.quat_to_matrix(traj.quat_wxyz), atol=1e-6)


def test_the_motion_really_rotates_the_body(rrd: Path, result: PipelineResult) -> None:
    # Coning: the body's z axis stays on a cone of half-angle 0.3 rad (simulate's default) about the world z.
    _, xyzw = _rows(_chunks(rrd)["world/reference"], "Transform3D:quaternion", 4)
    z_world = Rotation.from_quat(xyzw.astype(np.float64)).apply([0.0, 0.0, 1.0])
    tilt = np.arccos(np.clip(z_world[:, 2], -1, 1))
    assert tilt.max() > 0.1
    assert np.ptp(np.arctan2(z_world[:, 1], z_world[:, 0])) > np.pi


def test_reference_rows_only_where_it_covers_the_log(tmp_path: Path, result: PipelineResult) -> None:
    ref = result.reference
    assert ref is not None
    half = len(ref) // 2
    partial = OrientationSeries(ref.t_ns[:half], ref.quat_wxyz[:half], source="truth-half.csv")
    stream = result.stream
    res = run(stream, runs=["quat/exp/linear"], reference=partial)
    assert res.reference_wxyz is not None
    covered = np.isfinite(res.reference_wxyz[:, 0])
    assert 0 < covered.sum() < len(stream)
    path = tmp_path / "half.rrd"
    rrw.save(path, res)
    chunks = _chunks(path)
    t, xyzw = _rows(chunks["world/reference"], "Transform3D:quaternion", 4)
    np.testing.assert_array_equal(t, stream.t_ns[covered])
    np.testing.assert_array_equal(xyzw, so3.wxyz_to_xyzw(res.reference_wxyz[covered]).astype(np.float32))
    # Drift exists only where the reference does; it is written in full there.
    t_d, drift = _rows(chunks["plots/drift/quat_exp_linear"], "Scalars:scalars", 1)
    np.testing.assert_array_equal(t_d, stream.t_ns[covered])
    assert res.runs[0].error_deg is not None
    np.testing.assert_array_equal(drift[:, 0], res.runs[0].error_deg[covered])


def test_numerical_drift_series_is_the_trajectory_norm_error(rrd: Path, result: PipelineResult) -> None:
    chunks = _chunks(rrd)
    for name, out in zip(("quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh"), result.runs, strict=True):
        t, values = _rows(chunks[f"plots/numerical/{name}"], "Scalars:scalars", 1)
        assert out.trajectory.norm_error is not None
        np.testing.assert_array_equal(t, out.trajectory.t_ns)  # never decimated
        # Orders of magnitude above machine epsilon, so that 1e-16 and 1e-3 show on one axis.
        eps = np.finfo(np.float64).eps
        expected = np.log10(np.maximum(np.abs(out.trajectory.norm_error) / eps, 1.0))
        np.testing.assert_allclose(values[:, 0], expected, rtol=1e-15, atol=0)


def test_drift_series_is_the_geodesic_error_in_degrees(rrd: Path, result: PipelineResult) -> None:
    chunks = _chunks(rrd)
    assert result.reference_wxyz is not None
    ref = Rotation.from_quat(so3.wxyz_to_xyzw(result.reference_wxyz))
    for name, out in zip(("quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh"), result.runs, strict=True):
        t, drift = _rows(chunks[f"plots/drift/{name}"], "Scalars:scalars", 1)
        assert out.error_deg is not None
        np.testing.assert_array_equal(t, out.trajectory.t_ns)
        np.testing.assert_array_equal(drift[:, 0], out.error_deg)
        run_rot = Rotation.from_quat(so3.wxyz_to_xyzw(so3.quat_normalize(out.trajectory.quat_wxyz)))
        independent = np.degrees((ref.inv() * run_rot).magnitude())
        np.testing.assert_allclose(drift[:, 0], independent, atol=1e-6)
    # What the plot is for: the error jumps at the gap (0.3 s of coning bridged by one interval).
    t, drift = _rows(chunks["plots/drift/quat_exp_linear"], "Scalars:scalars", 1)
    gap = next(e for e in result.report.events if e.kind == "gap")
    before, after = drift[t <= gap.t0_ns, 0], drift[t >= gap.t1_ns, 0]
    assert before.max() < 0.01
    assert after.min() > 1.0


def _euler(chunks: dict[str, list[pa.RecordBatch]], name: str) -> tuple[np.ndarray, np.ndarray, int]:
    """(t, roll/pitch/yaw (N, 3)) at the orientation rows, and the NaN rows that break the lines."""
    columns, breaks = [], 0
    for angle in ("roll", "pitch", "yaw"):
        t, v = _rows(chunks[f"plots/euler/{angle}/{name}"], "Scalars:scalars", 1)
        ok = np.isfinite(v[:, 0])
        breaks += int(np.count_nonzero(~ok))
        columns.append((t[ok], v[ok, 0]))
    for t, _ in columns[1:]:
        np.testing.assert_array_equal(t, columns[0][0])
    return columns[0][0], np.stack([v for _, v in columns], axis=1), breaks


def test_euler_plots_are_zyx_roll_pitch_yaw_in_degrees(rrd: Path, result: PipelineResult) -> None:
    chunks = _chunks(rrd)
    traj = result.runs[0].trajectory
    t, rpy, _ = _euler(chunks, "quat_exp_linear")
    np.testing.assert_array_equal(t, traj.t_ns)
    ypr = Rotation.from_quat(so3.wxyz_to_xyzw(traj.quat_wxyz)).as_euler("ZYX", degrees=True)
    diff = (rpy - ypr[:, ::-1] + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(diff, 0.0, atol=1e-7)


def test_euler_lines_break_where_an_angle_wraps(tmp_path: Path) -> None:
    # A constant 1 rad/s yaw for 10 s wraps across ±180° at t = π and 3π s.
    m = sim.motion("constant", rate_hz=50.0, duration_s=10.0, axis=(0.0, 0.0, 1.0), rate_rad_s=1.0)
    res = run(sim.to_stream(m), runs=["quat/exp/linear"])
    path = tmp_path / "spin.rrd"
    rrw.save(path, res)
    t, yaw = _rows(_chunks(path)["plots/euler/yaw/quat_exp_linear"], "Scalars:scalars", 1)
    gaps = np.flatnonzero(np.isnan(yaw[:, 0]))
    assert len(gaps) == 2
    assert np.all(np.abs(t[gaps] * 1e-9 - t[0] * 1e-9 - np.array([np.pi, 3 * np.pi])) < 0.02)
    finite = yaw[np.isfinite(yaw[:, 0]), 0]
    assert np.max(np.abs(np.diff(finite))) > 300  # the wraps are there, between the pieces
    pieces = np.split(yaw[:, 0], gaps)
    assert all(np.max(np.abs(np.diff(p[np.isfinite(p)]))) < 5 for p in pieces)


def test_an_event_row_for_each_report_event(rrd: Path, result: PipelineResult) -> None:
    events = result.report.events
    gaps = [e for e in events if e.kind == "gap"]
    assert len(gaps) == 1
    assert gaps[0].t0_ns == result.stream.t_ns[399]
    chunks = _chunks(rrd)
    t, texts = _texts(chunks["events"], "TextLog:text")
    _, levels = _texts(chunks["events"], "TextLog:level")
    assert len(t) == len(events)
    np.testing.assert_array_equal(t, sorted(e.t0_ns for e in events))
    by_kind = {e.kind: e for e in events}
    for text, level in zip(texts, levels, strict=True):
        kind = text.split(" ", 1)[0]
        assert by_kind[kind].detail in text
        if kind == "gap":
            assert level == "WARN"


def test_event_markers_sit_on_each_drift_curve(rrd: Path, result: PipelineResult) -> None:
    chunks = _chunks(rrd)
    ev_t = np.array(sorted(e.t0_ns for e in result.report.events))
    for name, out in zip(("quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh"), result.runs, strict=True):
        t, y = _rows(chunks[f"plots/drift/{name}/events"], "Scalars:scalars", 1)
        np.testing.assert_array_equal(t, ev_t)
        assert out.error_deg is not None
        # Each event here starts on a sample, so the marker is the drift at that sample.
        idx = np.searchsorted(out.trajectory.t_ns, t)
        np.testing.assert_allclose(y[:, 0], out.error_deg[idx], rtol=0, atol=1e-12)


def test_a_run_event_is_marked_on_that_run_only(tmp_path: Path, result: PipelineResult) -> None:
    t_ns = result.stream.t_ns
    lock = Event("gimbal_lock", int(t_ns[600]), int(t_ns[700]), "pitch within 1° of ±90°")
    runs = list(result.runs)
    second = runs[1]
    runs[1] = dataclasses.replace(second, trajectory=dataclasses.replace(second.trajectory, events=(lock,)))
    report = dataclasses.replace(result.report, events=(*result.report.events, lock))
    res = dataclasses.replace(result, runs=tuple(runs), report=report)
    path = tmp_path / "lock.rrd"
    layout = rrw.save(path, res)
    assert layout.event_rows == len(report.events)
    chunks = _chunks(path)
    marked = {
        n: set(_rows(chunks[f"plots/drift/{n}/events"], "Scalars:scalars", 1)[0])
        for n in ("quat_exp_linear", "quat_rk4_linear", "quat_forward_zoh")
    }
    assert lock.t0_ns in marked["quat_rk4_linear"]
    assert lock.t0_ns not in marked["quat_exp_linear"]
    assert lock.t0_ns not in marked["quat_forward_zoh"]
    _, texts = _texts(chunks["events"], "TextLog:text")
    assert sum(tx.startswith("gimbal_lock ") for tx in texts) == 1


def test_decimation_of_orientation_above_the_stated_count_never_of_rates_drift_or_events(
    tmp_path: Path, result: PipelineResult
) -> None:
    n = len(result.stream)
    path = tmp_path / "small.rrd"
    layout = rrw.save(path, result, max_transforms=300)
    keep = rrw.decimation(n, 300)
    assert layout.stride == int(np.ceil(n / 300))
    chunks = _chunks(path)
    for name, out in zip(layout.runs, result.runs, strict=True):
        t, xyzw = _rows(chunks[f"world/{name}"], "Transform3D:quaternion", 4)
        assert len(t) == len(keep) == layout.transform_rows[f"world/{name}"]
        np.testing.assert_array_equal(t, result.stream.t_ns[keep])
        np.testing.assert_array_equal(xyzw, so3.wxyz_to_xyzw(out.trajectory.quat_wxyz[keep]).astype(np.float32))
        assert t[-1] == result.stream.t_ns[-1]
        # The Euler plots show the same orientation rows as the 3D view.
        t_e, rpy, _ = _euler(chunks, name)
        np.testing.assert_array_equal(t_e, result.stream.t_ns[keep])
        np.testing.assert_allclose(rpy, np.degrees(so3.quat_to_euler_zyx(out.trajectory.quat_wxyz[keep])), atol=1e-9)
        assert len(_rows(chunks[f"plots/drift/{name}"], "Scalars:scalars", 1)[0]) == n
        assert len(_rows(chunks[f"plots/drift/{name}/events"], "Scalars:scalars", 1)[0]) == len(result.report.events)
    assert len(_texts(chunks["events"], "TextLog:text")[0]) == len(result.report.events)
    np.testing.assert_array_equal(_rows(chunks["plots/gyro"], "Scalars:scalars", 3)[1], result.stream.omega_b)
    t_ref, _ = _rows(chunks["world/reference"], "Transform3D:quaternion", 4)
    np.testing.assert_array_equal(t_ref, result.stream.t_ns[keep])


def test_no_decimation_at_or_below_the_count() -> None:
    np.testing.assert_array_equal(rrw.decimation(rrw.MAX_TRANSFORMS), np.arange(rrw.MAX_TRANSFORMS))
    assert len(rrw.decimation(rrw.MAX_TRANSFORMS + 1)) < rrw.MAX_TRANSFORMS
    np.testing.assert_array_equal(rrw.decimation(5000, 5000), np.arange(5000))
    np.testing.assert_array_equal(rrw.decimation(10, 3), [0, 4, 8, 9])
    np.testing.assert_array_equal(rrw.decimation(9, 3), [0, 3, 6, 8])
    assert rrw.decimation(0).size == 0


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 200_000), max_rows=st.integers(1, 5_000))
def test_decimation_keeps_ends_and_a_uniform_stride(n: int, max_rows: int) -> None:
    idx = rrw.decimation(n, max_rows)
    assert idx[0] == 0
    assert idx[-1] == n - 1
    assert len(idx) <= max_rows + 1
    steps = np.diff(idx)
    assert np.all(steps > 0)
    if n > max_rows:
        stride = -(-n // max_rows)
        assert np.all(steps[:-1] == stride)
        assert steps[-1] <= stride


def test_blueprint_opens_on_3d_views_beside_the_plots_named_after_the_input(rrd: Path) -> None:
    chunks = _chunks(rrd, blueprint=True)
    views: dict[str, tuple[str, str]] = {}
    containers: list[str] = []
    for batches in chunks.values():
        for b in batches:
            names = b.schema.names
            if "ViewBlueprint:display_name" in names:
                row = {n: b.column(n).to_pylist()[0][0] for n in names if n.startswith("ViewBlueprint:")}
                views[row["ViewBlueprint:display_name"]] = (
                    row["ViewBlueprint:class_identifier"],
                    row["ViewBlueprint:space_origin"],
                )
            if "ContainerBlueprint:display_name" in names:
                containers += [r[0] for r in b.column("ContainerBlueprint:display_name").to_pylist() if r]
    for label in RUNS:
        assert views[label] == ("3D", "world")
    assert views["drift vs reference (deg)"] == ("TimeSeries", "plots/drift")
    for angle in ("roll", "pitch", "yaw"):
        assert views[f"{angle} (deg, ZYX)"] == ("TimeSeries", f"plots/euler/{angle}")
    assert views["ω_b as recorded (rad/s)"] == ("TimeSeries", "plots/gyro")
    assert views["legend"] == ("2D", "legend")
    assert views["events (time since the first sample)"][0] == "TextLog"
    assert "flight_07.csv" in containers
    props = [b for b in _chunks(rrd).get("__properties!static", []) if "RecordingInfo:name" in b.schema.names]
    assert props[0].column("RecordingInfo:name").to_pylist() == [["flight_07.csv"]]


def test_rerun_rrd_verify_accepts_the_file(rrd: Path) -> None:
    done = subprocess.run(
        [rrw.rerun_executable(), "rrd", "verify", str(rrd)], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr


def test_writer_registry_writes_rrd(tmp_path: Path, result: PipelineResult) -> None:
    from imuprop import writers

    path = tmp_path / "out.rrd"
    assert writers.write(path, result) == [path]
    assert [r.application_id for r in RrdReader(path).recordings()] == ["imuprop"]


def test_single_run_without_reference_has_no_drift(tmp_path: Path) -> None:
    m = sim.motion("constant", rate_hz=100.0, duration_s=2.0)
    stream = sim.to_stream(m).replace(reference=None)
    res = run(stream, runs=["quat/exp/linear"])
    path = tmp_path / "plain.rrd"
    layout = rrw.save(path, res)
    assert layout.drift_rows == {}
    keys = {k for k in _chunks(path) if not k.endswith("!static") and not k.startswith("__")}
    assert keys == {
        "plots/gyro",
        "world/quat_exp_linear",
        *(f"plots/euler/{a}/quat_exp_linear" for a in ("roll", "pitch", "yaw")),
        "plots/numerical/quat_exp_linear",
    }


def test_entity_names_from_labels() -> None:
    assert rrw.entity_name("quat/exp/linear") == "quat_exp_linear"
    assert rrw.run_names(["quat/exp/linear", "quat/exp/linear", "reference"]) == (
        "quat_exp_linear",
        "quat_exp_linear_2",
        "reference_2",
    )


# --- errors and the view command's decisions ----------------------------------------------


def _one_line(exc: ImuPropError) -> str:
    text = str(exc)
    assert "\n" not in text
    return text


def test_missing_folder_is_a_one_line_output_error(tmp_path: Path, result: PipelineResult) -> None:
    target = tmp_path / "nope" / "x.rrd"
    with pytest.raises(OutputError) as info:
        rrw.save(target, result)
    assert str(target) in _one_line(info.value)
    assert not target.parent.exists()


def test_a_folder_as_target_is_refused(tmp_path: Path, result: PipelineResult) -> None:
    folder = tmp_path / "x.rrd"
    folder.mkdir()
    with pytest.raises(OutputError, match="found a folder"):
        rrw.save(folder, result)


def test_view_save_needs_rrd_suffix(tmp_path: Path, result: PipelineResult) -> None:
    with pytest.raises(OutputError, match=r"expected a \.rrd file"):
        rrw.view(result, save_to=tmp_path / "x.png", spawn_viewer=False)


def _no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")


def test_spawn_without_display_says_how_to_save(monkeypatch: pytest.MonkeyPatch, result: PipelineResult) -> None:
    _no_display(monkeypatch)
    assert not rrw.display_available()
    with pytest.raises(OutputError) as info:
        rrw.view(result, spawn_viewer=True)
    assert "save_to='FILE.rrd'" in _one_line(info.value)


def test_view_without_display_saves_and_says_how_to_open(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, result: PipelineResult
) -> None:
    _no_display(monkeypatch)
    outcome = rrw.view(result, folder=tmp_path)
    assert outcome.saved == tmp_path / "flight_07.rrd"
    assert outcome.port is None
    assert f"rerun {outcome.saved}" in outcome.messages[-1]
    assert len(_texts(_chunks(outcome.saved)["events"], "TextLog:text")[0]) == len(result.report.events)


def test_view_save_writes_only_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, result: PipelineResult
) -> None:
    monkeypatch.setenv("DISPLAY", ":99")  # a display would exist, but --save alone does not spawn
    called: list[Any] = []
    monkeypatch.setattr(rerun_command, "spawn", lambda *a, **k: called.append(a))
    outcome = rrw.view(result, save_to=tmp_path / "v.rrd")
    assert outcome.saved == tmp_path / "v.rrd"
    assert called == []
    assert outcome.messages == (f"wrote {tmp_path / 'v.rrd'}",)


POOL = (
    "quat/exp/linear",
    "quat/rk4/linear",
    "quat/forward/zoh",
    "matrix/exp/linear",
    "matrix/forward/zoh",
    "euler/rk4/linear",
    "euler/forward/zoh",
)


def _walk(node: Any, views: list[Any], containers: list[Any]) -> None:
    if isinstance(node, rrb.Container):
        containers.append(node)
        for child in node.contents:
            _walk(child, views, containers)
    else:
        views.append(node)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7])
def test_the_layout_has_no_empty_cell_and_every_view_titled(n: int) -> None:
    from imuprop.rerun.blueprint import EVENTS_VIEW, LEGEND_VIEW, blueprint, view_titles

    m = sim.motion("constant", rate_hz=100.0, duration_s=1.0)
    res = run(sim.to_stream(m, source="spin.csv"), runs=list(POOL[:n]))
    views: list[Any] = []
    containers: list[Any] = []
    _walk(blueprint(res).root_container, views, containers)
    # Rows and columns only, each filled: a grid would leave empty cells for some counts.
    assert {c.kind.name for c in containers} <= {"Horizontal", "Vertical"}
    assert all(len(c.contents) >= 1 for c in containers)
    names = [v.name for v in views]
    titles = view_titles(res)
    assert sorted(names) == sorted([*POOL[:n], *titles.values(), LEGEND_VIEW, EVENTS_VIEW])
    # Each plot names its quantity and unit.
    assert all(t.endswith(("(deg)", "(deg, ZYX)", "(rad/s)")) or "log10(|x| / 2.2e-16)" in t for t in titles.values())
    assert list(titles) == [
        "plots/drift",
        "plots/euler/roll",
        "plots/euler/pitch",
        "plots/euler/yaw",
        "plots/gyro",
        *(["plots/numerical"] if any(not s.startswith("euler") for s in POOL[:n]) else []),
    ]


def test_value_axis_is_widened_for_labels_but_never_squashes_the_data() -> None:
    from imuprop.rerun.layout import labelled_range

    # A span just under a power of ten on a short axis: widened to the next multiple, a second label.
    lo, hi = labelled_range(0.05, 0.95, length_px=60.0, label_px=26.0)
    assert lo <= 0.0
    assert hi >= 1.0
    # Wrapped angles over ±190°: widening to a 1000° axis would leave the data a band of it.
    lo, hi = labelled_range(-190.0, 190.0, length_px=100.0, label_px=26.0)
    assert (hi - lo) <= 1.5 * 380.0 * 1.2
    assert lo <= -190.0
    assert hi >= 190.0
