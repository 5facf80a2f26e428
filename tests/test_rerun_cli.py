"""Rerun output from the command line (integrate -o .rrd, compare --rrd, view) and on a real recording."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from click.testing import CliRunner
from numpy.typing import NDArray
from rerun.chunk import RrdReader

from imuprop import so3
from imuprop.cli import cli


@pytest.fixture(autouse=True)
def _private_dirs(private_home: Path) -> None:
    """Every test here runs with rerun's (and Mesa's) folders in tmp_path."""


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def log(tmp_path: Path) -> Path:
    """3 s of a constant 0.9 rad/s about (1, 2, 2)/3 at 100 Hz, with its truth columns."""
    path = tmp_path / "constant.csv"
    code, _, err = invoke(
        "simulate", "constant", "-o", str(path), "--rate", "100", "--duration", "3",
        "--param", "axis=1,2,2", "--param", "rate_rad_s=0.9",
    )  # fmt: skip
    assert code == 0, err
    return path


def _temporal(path: Path) -> dict[str, list[pa.RecordBatch]]:
    out: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static and not chunk.entity_path.startswith("/__"):
            out[chunk.entity_path.lstrip("/")].append(chunk.to_record_batch())
    return out


def _column(batches: list[pa.RecordBatch], column: str, width: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([b.column("stamp").cast(pa.int64()).to_numpy() for b in batches])
    values = []
    for b in batches:
        flat = b.column(column).flatten()  # one list per row
        if pa.types.is_fixed_size_list(flat.type):  # quaternions: a fixed-size list of 4
            flat = flat.flatten()
        values.append(flat.to_numpy(zero_copy_only=False).reshape(-1, width))
    v = np.concatenate(values)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _closed_form(t_ns: NDArray[np.int64]) -> NDArray[np.float64]:
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    return so3.quat_exp((t_ns - t_ns[0])[:, None] * 1e-9 * 0.9 * axis)


def test_integrate_o_rrd_holds_the_closed_form_motion(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.rrd"
    code, _, err = invoke("integrate", str(log), "-o", str(out), "--method", "quat", "--solver", "exp",
                          "--omega", "linear")  # fmt: skip
    assert code == 0, err
    assert f"wrote {out}" in err
    t, xyzw = _column(_temporal(out)["world/quat_exp_linear"], "Transform3D:quaternion", 4)
    np.testing.assert_array_equal(t, np.arange(301) * 10_000_000)
    wxyz = so3.xyzw_to_wxyz(xyzw.astype(np.float64))
    # float32 storage: the angle to the exact rotation is at the float32 resolution.
    assert np.max(so3.geodesic_angle(wxyz, _closed_form(t))) < 1e-6


def test_compare_rrd_has_every_run_and_its_drift(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "cmp.rrd"
    code, _, err = invoke("compare", str(log), "--runs", "quat/exp/linear,quat/forward/zoh", "--reference",
                          str(log), "--rrd", str(out))  # fmt: skip
    assert code == 0, err
    chunks = _temporal(out)
    assert {"world/quat_exp_linear", "world/quat_forward_zoh", "world/reference"} <= set(chunks)
    _, exact = _column(chunks["plots/drift/quat_exp_linear"], "Scalars:scalars", 1)
    _, forward = _column(chunks["plots/drift/quat_forward_zoh"], "Scalars:scalars", 1)
    assert len(exact) == len(forward) == 301
    assert exact.max() < 1e-9  # the exponential is exact for a constant rate
    assert forward[-1, 0] > 1e-3  # forward Euler drifts off it


def test_view_save_writes_the_file(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "view.rrd"
    code, _, err = invoke("view", str(log), "--runs", "quat/exp/linear", "--save", str(out))
    assert code == 0, err
    assert err.strip() == f"wrote {out}"
    assert "world/quat_exp_linear" in _temporal(out)


def test_view_without_display_saves_beside_and_says_how_to_open(
    log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, _, err = invoke("view", str(log), "--runs", "quat/exp/linear")
    assert code == 0, err
    assert (work / "constant.rrd").is_file()
    assert f"rerun {work / 'constant.rrd'}" in err


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--save", "x.png"], 1, "--save x.png: expected a .rrd file for the recording"),
        (["--screenshot", "x.jpg"], 1, "--screenshot x.jpg: expected a .png file for the screenshot"),
        (["--save", "missing/x.rrd"], 1, "--save missing/x.rrd: folder missing does not exist"),
        (["--spawn"], 1, "expected a display ($DISPLAY or $WAYLAND_DISPLAY), found none; use --save FILE.rrd"),
        (["--at", "1"], 2, "--at needs --screenshot"),
    ],
)
def test_view_refuses_before_any_work(
    log: Path, tmp_path: Path, *, monkeypatch: pytest.MonkeyPatch, args: list[str], code: int, message: str
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    got, _, err = invoke("view", str(log), *args)
    assert got == code
    assert message in err
    if code == 1:
        assert len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix in (".rrd", ".png")) == []


def test_screenshot_without_vulkan_is_refused_before_any_work_naming_the_png(
    log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    from imuprop import pipeline
    from imuprop.rerun import render

    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(render, "VULKAN_ICD_DIRS", (str(tmp_path / "icd.d"),))
    monkeypatch.delenv("VK_ICD_FILENAMES", raising=False)
    monkeypatch.delenv("VK_DRIVER_FILES", raising=False)
    ran: list[object] = []
    monkeypatch.setattr(pipeline, "run", lambda *a, **k: ran.append(a))
    png = tmp_path / "shot.png"
    code, _, err = invoke("view", str(log), "--screenshot", str(png))
    assert code == 1
    assert err.startswith(f"Error: {png}: headless rendering needs Vulkan")
    assert "mesa-vulkan-drivers" in err
    assert ".rrd" not in err
    assert ran == []
    assert not png.exists()


def test_screenshot_time_outside_the_log_names_the_flag_and_the_log(
    log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from imuprop.rerun import render

    monkeypatch.setattr(render, "renderer_problem", lambda: None)  # refused before the renderer would start
    png = tmp_path / "shot.png"
    code, _, err = invoke("view", str(log), "--runs", "quat/exp/linear", "--screenshot", str(png), "--at", "9")
    assert code == 1
    assert "--at 9: expected seconds within 0..3 of constant.csv" in err
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == ["constant.csv"]


@pytest.mark.realdata
def test_real_deg_s_table_reaches_rerun_in_rad_s_with_every_event(realdata: Path, tmp_path: Path) -> None:
    import imuprop
    from imuprop import rerun as rrw
    from imuprop.pipeline import run

    path = realdata / "x-io-fusion" / "sensor_data.csv"
    raw = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3))
    result = run(imuprop.read(str(path)), runs=["quat/exp/linear"])
    out = tmp_path / "xio.rrd"
    layout = rrw.save(out, result)
    chunks = _temporal(out)
    t, omega = _column(chunks["plots/gyro"], "Scalars:scalars", 3)
    assert len(t) == len(result.stream) == 13_514  # the README's row count, no repair needed
    np.testing.assert_allclose(omega, np.radians(raw[:, 1:4]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose((t - t[0]) * 1e-9, raw[:, 0] - raw[0, 0], atol=1e-9)
    assert np.abs(omega).max() > np.radians(300)  # |ω| up to 365 deg/s
    texts = [r[0] for b in chunks.get("events", []) for r in b.column("TextLog:text").to_pylist()]
    n_events = sum(not text.startswith(" ") for text in texts)  # a long detail continues on indented rows
    assert n_events == layout.event_rows == len(result.report.events)
    assert layout.transform_rows["world/quat_exp_linear"] == 13_514


@pytest.mark.realdata
def test_euroc_recording_shows_the_ground_truth_and_sub_degree_drift(realdata: Path, tmp_path: Path) -> None:
    import imuprop
    from imuprop import rerun as rrw
    from imuprop.pipeline import run
    from imuprop.reference import load_reference

    base = realdata / "euroc-v1_02" / "imu_excerpt" / "mav0"
    stream = imuprop.read(str(base / "imu0" / "data.csv"))
    reference = load_reference(base / "gt0" / "data.csv", log=stream.source)
    gt = np.loadtxt(base / "gt0" / "data.csv", delimiter=",", comments="#", usecols=(0, 11, 12, 13))
    # The ground truth's own gyro bias (README: within 0.61° of the truth over the 39 s overlap).
    result = run(stream, runs=["quat/exp/linear"], reference=reference, bias=tuple(gt[0, 1:4]))
    out = tmp_path / "euroc.rrd"
    layout = rrw.save(out, result)
    assert result.reference_wxyz is not None
    covered = np.isfinite(result.reference_wxyz[:, 0])
    assert 0.9 * 39 < covered.sum() / 200 < 40  # ~39 s of the 40 s excerpt overlap, at 200 Hz
    chunks = _temporal(out)
    t_ref, ref_xyzw = _column(chunks["world/reference"], "Transform3D:quaternion", 4)
    np.testing.assert_array_equal(t_ref, result.stream.t_ns[covered])
    assert layout.transform_rows["world/reference"] == covered.sum()
    # EuRoC's q_RS is w-first; the recording holds it scalar last.
    np.testing.assert_array_equal(ref_xyzw, so3.wxyz_to_xyzw(result.reference_wxyz[covered]).astype(np.float32))
    t_d, drift = _column(chunks["plots/drift/quat_exp_linear"], "Scalars:scalars", 1)
    np.testing.assert_array_equal(t_d, result.stream.t_ns[covered])
    assert 0.05 < drift.max() < 0.7
