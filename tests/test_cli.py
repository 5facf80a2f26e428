"""The command line end to end: simulate → integrate → CSV/TUM/JSON, and its error contract."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from numpy.typing import NDArray

from imuprop import so3
from imuprop.cli import cli

REPORT_KEYS = {"schema_version", "imuprop_version", "input", "stream", "bias", "reference", "runs", "events"}


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def constant_log(tmp_path: Path) -> Path:
    path = tmp_path / "constant.csv"
    code, _, err = invoke(
        "simulate",
        "constant",
        "-o",
        str(path),
        "--rate",
        "100",
        "--duration",
        "3",
        "--param",
        "axis=1,2,2",
        "--param",
        "rate_rad_s=0.9",
    )
    assert code == 0, err
    return path


def closed_form(t_ns: NDArray[np.int64]) -> NDArray[np.float64]:
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    return so3.quat_exp((t_ns - t_ns[0])[:, None] * 1e-9 * 0.9 * axis)


def test_simulate_integrate_writes_csv_tum_and_report(constant_log: Path, tmp_path: Path) -> None:
    out_csv, out_tum, out_json = tmp_path / "o.csv", tmp_path / "o.tum", tmp_path / "o.json"
    code, stdout, err = invoke(
        "integrate",
        str(constant_log),
        "-o",
        str(out_csv),
        "-o",
        str(out_tum),
        "--report",
        str(out_json),
        "--method",
        "quat",
        "--solver",
        "exp",
        "--omega",
        "linear",
    )
    assert code == 0, err
    assert "quat/exp/linear" in stdout

    header = out_csv.read_text().splitlines()[0].split(",")
    assert header[:8] == ["t_ns", "qw", "qx", "qy", "qz", "roll_deg", "pitch_deg", "yaw_deg"]
    rows = np.loadtxt(out_csv, delimiter=",", skiprows=1, dtype=str)
    t_ns = rows[:, 0].astype(np.int64)
    assert t_ns.size == 301
    np.testing.assert_array_equal(t_ns, np.rint(np.arange(301) * 1e7).astype(np.int64))
    quat = rows[:, 1:5].astype(float)
    # A constant rate is integrated exactly by the exponential: float64 rounding only.
    assert np.max(so3.geodesic_angle(quat, closed_form(t_ns))) < 1e-12
    rpy = np.radians(rows[:, 5:8].astype(float))
    assert np.max(so3.geodesic_angle(so3.euler_zyx_to_quat(rpy), quat)) < 1e-12

    tum = out_tum.read_text().splitlines()
    body = [ln for ln in tum if not ln.startswith("#")]
    assert len(body) == 301
    fields = body[-1].split(" ")
    assert len(fields) == 8
    sec, frac = fields[0].split(".")
    assert len(frac) == 9
    assert int(sec) * 10**9 + int(frac) == t_ns[-1]
    assert fields[1:4] == ["0", "0", "0"]
    np.testing.assert_array_equal([float(v) for v in fields[4:]], quat[-1][[1, 2, 3, 0]])

    report = json.loads(out_json.read_text())
    assert set(report) >= REPORT_KEYS
    assert report["schema_version"] == 1
    assert report["input"]["format"] == "csv"
    assert report["stream"]["samples"] == 301
    assert report["stream"]["dt_ns"]["median"] == 10_000_000
    run = report["runs"][0]
    assert (run["method"], run["solver"], run["omega"]) == ("quat", "exp", "linear")
    np.testing.assert_allclose(run["final_quat_wxyz"], quat[-1], rtol=0, atol=1e-15)
    assert run["drift"]["against"] == "reference"
    assert run["drift"]["max_deg"] < 1e-9


def test_initial_orientation_option(constant_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "o.csv"
    code, _, err = invoke("integrate", str(constant_log), "-o", str(out), "--initial", "10,-20,30")
    assert code == 0, err
    q = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    q0 = so3.euler_zyx_to_quat(np.radians([10.0, -20.0, 30.0]))
    assert so3.geodesic_angle(q[0], q0) < 1e-15
    # q(t) = q0 ⊗ exp(ω_b t): body rates act on the right
    expected = so3.quat_multiply(q0, closed_form(np.rint(np.arange(301) * 1e7))[-1])
    assert so3.geodesic_angle(q[-1], expected) < 1e-12


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n", "found none"),
        (b"foo,bar\n1,2\n", "columns: foo, bar"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n1,0,0,0\n2,zero,0,0\n", "expected numbers"),
        (bytes(range(256)) * 8, "binary"),
    ],
)
def test_bad_input_exits_1_with_one_line(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    code, _, err = invoke("integrate", str(path), "-o", str(tmp_path / "out.csv"))
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("Error: ")
    assert str(path) in lines[0]
    assert message in lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "args",
    [
        ["info", "{log}"],
        ["integrate", "{log}", "-o", "{tmp}/out.csv"],
        ["compare", "{log}"],
        ["view", "{log}", "--save", "{tmp}/out.rrd"],
        ["noise", "{log}"],
        ["batch", "{log}", "--table", "{tmp}/t.parquet"],
    ],
    ids=lambda a: a[0],
)
def test_a_missing_log_is_the_inputs_fault_not_usage(tmp_path: Path, args: list[str]) -> None:
    missing = tmp_path / "nope.csv"
    code, _, err = invoke(*(a.format(log=missing, tmp=tmp_path) for a in args))
    assert code == 1
    assert err.count("\n") == 1, err
    assert err.startswith(f"Error: {missing}: no such file")


def test_a_missing_or_folder_noise_model_is_named(constant_log: Path, tmp_path: Path) -> None:
    for target, found in ((tmp_path / "nope.json", "no such file or directory"), (tmp_path, "is a directory")):
        code, _, err = invoke("compare", str(constant_log), "--noise", str(target))
        assert code == 1
        assert err == f"Error: {target}: noise: {found}\n"


def test_unknown_output_suffix_is_refused_before_reading(constant_log: Path, tmp_path: Path) -> None:
    code, _, err = invoke("integrate", str(constant_log), "-o", str(tmp_path / "out.xyz"))
    assert code == 1
    assert "unknown output suffix '.xyz'" in err


@pytest.mark.parametrize("name", ["out.", ".csv", ".MCAP"])
def test_an_output_name_that_is_only_a_suffix_or_ends_in_a_dot_is_refused(
    constant_log: Path, tmp_path: Path, name: str
) -> None:
    # Path('out.').suffix and Path('.csv').suffix are empty: the name was written as a ROS 2 bag folder.
    code, _, err = invoke("integrate", str(constant_log), "-o", str(tmp_path / name))
    assert code == 1
    assert err.startswith(f"Error: {tmp_path / name}: expected a name with a suffix (.csv, ")
    assert err.endswith(f"or a ROS 2 bag folder's name, found {name!r}\n")
    assert not (tmp_path / name).exists()
    code, _, err = invoke("simulate", "still", "-o", str(tmp_path / name), "--duration", "1")
    assert code == 1
    assert err == (
        f"Error: {tmp_path / name}: expected a name with a suffix (.csv, .bag, .mcap) or a ROS 2 bag folder's name, "
        f"found {name!r}\n"
    )
    assert not (tmp_path / name).exists()


def test_usage_errors_exit_2(constant_log: Path) -> None:
    code, _, err = invoke("integrate", str(constant_log), "-o", "x.csv", "--method", "nope")
    assert code == 2
    assert "nope" in err
    code, _, _ = invoke("integrate", str(constant_log))
    assert code == 2


def test_console_script_runs_as_a_process(constant_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    proc = subprocess.run(
        [sys.executable, "-m", "imuprop.cli", "integrate", str(constant_log), "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().count("\n") == 302
    bad = tmp_path / "bad.csv"
    bad.write_text("")
    proc = subprocess.run(
        [sys.executable, "-m", "imuprop.cli", "integrate", str(bad), "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 1
    assert proc.stderr.count("\n") == 1


def test_output_onto_the_input_log_is_refused(constant_log: Path) -> None:
    before = constant_log.read_bytes()
    code, _, err = invoke("integrate", str(constant_log), "-o", str(constant_log))
    assert code == 1
    assert "refusing to overwrite the input" in err
    assert constant_log.read_bytes() == before


def test_unwritable_recording_is_a_one_line_error(constant_log: Path, tmp_path: Path) -> None:
    target = tmp_path / "ro"
    target.mkdir()
    (target / "x.rrd").mkdir()  # a folder where the file should go
    code, _, err = invoke("integrate", str(constant_log), "-o", str(target / "x.rrd"))
    assert code == 1
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_view_default_save_path_never_overwrites(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from imuprop.rerun import default_save_path

    result = SimpleNamespace(stream=SimpleNamespace(source=str(tmp_path / "flight.bag")))
    first = default_save_path(result, tmp_path)  # type: ignore[arg-type]
    assert first == tmp_path / "flight.rrd"
    first.write_bytes(b"keep")
    second = default_save_path(result, tmp_path)  # type: ignore[arg-type]
    assert second == tmp_path / "flight-1.rrd"
    assert first.read_bytes() == b"keep"


@pytest.mark.parametrize(
    ("method", "columns"), [("quat", ["norm_error"]), ("matrix", ["orthogonality_error", "det_error"])]
)
def test_numerical_drift_columns_follow_the_method(
    constant_log: Path, tmp_path: Path, method: str, columns: list[str]
) -> None:
    import pyarrow.parquet as pq

    out_csv, out_pq = tmp_path / "o.csv", tmp_path / "o.parquet"
    code, _, err = invoke(
        "integrate",
        str(constant_log),
        "-o",
        str(out_csv),
        "-o",
        str(out_pq),
        "--method",
        method,
        "--solver",
        "forward",
        "--renormalize",
        "never",
    )
    assert code == 0, err
    header = out_csv.read_text().splitlines()[0].split(",")
    assert header[-len(columns) :] == columns
    table = pq.read_table(out_pq)
    first = np.asarray(table.column(columns[0]))
    # Forward Euler leaves the manifold by a known amount each step: ‖q‖ grows by √(1 + (|ω|h/2)²).
    h, w = 0.01, 0.9
    if method == "quat":
        expected = (1 + (w * h / 2) ** 2) ** (np.arange(first.size) / 2) - 1
        np.testing.assert_allclose(first, expected, rtol=1e-9, atol=1e-15)
    else:
        assert first[0] == 0.0
        assert np.all(np.diff(first[1:]) > 0)  # the matrix drifts off SO(3) monotonically
    csv_values = np.loadtxt(out_csv, delimiter=",", skiprows=1, usecols=header.index(columns[0]))
    np.testing.assert_array_equal(csv_values, first)


def test_hard_link_to_the_input_is_refused(constant_log: Path, tmp_path: Path) -> None:
    import os

    link = tmp_path / "same.csv"
    os.link(constant_log, link)
    before = constant_log.read_bytes()
    code, _, err = invoke("integrate", str(constant_log), "-o", str(link))
    assert code == 1
    assert "refusing to overwrite the input" in err
    assert constant_log.read_bytes() == before


def test_simulate_keeps_integer_stamps_exact(tmp_path: Path) -> None:
    out = tmp_path / "epoch.csv"
    code, _, err = invoke(
        "simulate", "coning", "-o", str(out), "--duration", "0.1", "--param", "t0_ns=1700000000123456789"
    )
    assert code == 0, err
    first = out.read_text().splitlines()[1].split(",")[0]
    assert first == "1700000000123456789"


@pytest.mark.parametrize(
    "args",
    [
        ["--rate", "1e-9"],
        ["--duration", "1e-9"],
        ["--storage", "mcap"],
        ["--param", "rate_hz=100"],  # motion()'s own argument, not a parameter: a TypeError once
        ["--param", "duration-s=2"],
    ],
)
def test_simulate_refuses_degenerate_requests(tmp_path: Path, args: list[str]) -> None:
    code, _, err = invoke("simulate", "constant", "-o", str(tmp_path / "x.csv"), *args)
    assert code in (1, 2)
    assert "Traceback" not in err
    assert not (tmp_path / "x.csv").exists()


def test_huge_renormalize_interval_means_never(constant_log: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert invoke("integrate", str(constant_log), "-o", str(a), "--renormalize", "99999999999999999999999")[0] == 0
    assert invoke("integrate", str(constant_log), "-o", str(b), "--renormalize", "never")[0] == 0
    assert a.read_text() == b.read_text()


def test_parquet_holds_a_boolean_gimbal_column_and_the_whole_run_configuration(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    import imuprop

    log = tmp_path / "gimbal.csv"
    assert invoke("simulate", "gimbal-pass", "-o", str(log), "--rate", "100", "--duration", "6")[0] == 0
    out_pq, out_csv, out_json = tmp_path / "o.parquet", tmp_path / "o.csv", tmp_path / "o.json"
    code, _, err = invoke(
        "integrate", str(log), "-o", str(out_pq), "-o", str(out_csv), "--report", str(out_json),
        "--method", "euler", "--bias", "fit", "--time-offset", "0.002", "--renormalize", "never",
    )  # fmt: skip
    assert code == 0, err
    table = pq.read_table(out_pq)
    assert table.schema.field("near_gimbal_lock").type == pa.bool_()
    flags = np.asarray(table.column("near_gimbal_lock"))
    header = out_csv.read_text().splitlines()[0].split(",")
    csv_flags = np.loadtxt(out_csv, delimiter=",", skiprows=1, usecols=header.index("near_gimbal_lock"))
    np.testing.assert_array_equal(flags, csv_flags == 1)
    assert flags.any()  # the pass through pitch 90°
    assert not flags.all()
    meta = json.loads(table.schema.metadata[b"imuprop"])
    report = json.loads(out_json.read_text())
    assert meta["imuprop_version"] == imuprop.__version__
    assert meta["run"] == {
        "label": "euler/rk4/cubic",
        "method": "euler",
        "solver": "rk4",
        "omega": "cubic",
        "omega_frame": "body",
        "renormalize": "never",
        "frame": "q_ib body->world",
    }
    assert meta["bias"] == report["bias"]
    assert meta["bias"]["mode"] == "fit"
    assert meta["fit"] == {k: report["bias"][k] for k in ("iterations", "rms_deg", "samples", "fit_run")}
    assert meta["reference"] == report["reference"]
    assert meta["time_offset_ns"] == 2_000_000
    assert meta["input"] == report["input"]
    assert meta["alignment"] == report["alignment"]
    assert meta["policy"] == report["stream"]["policy"]
    assert meta["drift_against"] == "reference"


@pytest.mark.parametrize("method", ["euler", "quat"])
def test_integrate_says_where_the_run_passed_near_gimbal_lock(tmp_path: Path, method: str) -> None:
    log = Path(__file__).parent.parent / "sample_data" / "gimbal_pass.csv"
    report = tmp_path / "report.json"
    args = ["integrate", str(log), "--method", method, "-o", str(tmp_path / "out.csv"), "--report", str(report)]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    (event,) = json.loads(report.read_text())["runs"][0]["events"]
    data = event["data"]
    t0_ns = json.loads(report.read_text())["stream"]["t0_ns"]
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith("gimbal lock:")]
    assert line == (
        f"gimbal lock: 1 pass within 1° of pitch ±90° (at +{(event['t0_ns'] - t0_ns) * 1e-9:.3f} s for "
        f"{data['samples']} samples, min |cos pitch| {data['min_abs_cos_pitch']:.3g}): {data['action']}"
    )
    # The Euler run is told it departs from the others there; the quaternion run that it is not affected.
    assert ("depart" in line) == (method == "euler")
    assert ("unaffected" in line) == (method == "quat")
    clean = CliRunner().invoke(cli, ["integrate", str(log.with_name("coning.csv")), "-o", str(tmp_path / "c.csv")])
    assert clean.exit_code == 0, clean.output
    assert "gimbal" not in clean.stdout
    # Alone, what the Euler run's pass cost is not measured: it is warned about without a bias being blamed.
    warnings = [ln for ln in res.stdout.splitlines() if ln.startswith("WARNING")]
    if method == "euler":
        (warning,) = warnings
        assert "it passed through gimbal lock" in warning
        assert warning.endswith("compare --runs quat,euler measures what each pass cost.")
    else:
        assert warnings == []


def test_integrate_warns_of_a_large_drift_as_compare_does(tmp_path: Path) -> None:
    # The biased log without a bias correction: 5.6° off after 12 s; the same two lines as compare's summary.
    log = Path(__file__).parent.parent / "sample_data" / "biased_still_start.csv"
    out = ["-o", str(tmp_path / "out.csv")]
    integrate = CliRunner().invoke(cli, ["integrate", str(log), *out], catch_exceptions=False)
    compare = CliRunner().invoke(cli, ["compare", str(log), "--runs", "quat"], catch_exceptions=False)
    warned = [[ln for ln in res.stdout.splitlines() if ln.startswith("WARNING")] for res in (integrate, compare)]
    assert warned[0] == warned[1]
    assert len(warned[0]) == 2
    assert "with no bias correction" in warned[0][0]
    assert "--bias fit" in warned[0][1]
    fixed = CliRunner().invoke(cli, ["integrate", str(log), *out, "--bias", "static"], catch_exceptions=False)
    assert "WARNING" not in fixed.stdout


@pytest.mark.parametrize("command", ["integrate", "compare"])
def test_memory_running_out_past_the_reader_names_the_log(
    constant_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    import imuprop.logrun

    def short_of_memory(*_args: object, **_kwargs: object) -> None:
        raise MemoryError("Unable to allocate 2.91 TiB for an array with shape (400000000001,) and data type int64")

    monkeypatch.setattr(imuprop.logrun, "run", short_of_memory)
    out = ["-o", str(tmp_path / "out.csv")] if command == "integrate" else []
    result = CliRunner().invoke(cli, [command, str(constant_log), *out, "-q"])
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {constant_log}: ran out of memory processing it: Unable to allocate 2.91 TiB for an array"
        " with shape (400000000001,) and data type int64\n"
    )
