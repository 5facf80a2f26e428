"""`imuprop compare` on the command line: table, JSON report, recording, and the error contract."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from click.testing import CliRunner, Result
from numpy.typing import NDArray

from imuprop import simulate
from imuprop.cli import cli
from imuprop.model import OrientationSeries
from imuprop.simulate.logs import write_log

if TYPE_CHECKING:
    from rosbags.typesys.store import MsgType

BIAS = np.array([0.004, -0.012, 0.031])  # rad/s


def _compare(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, ["compare", *map(str, args)], catch_exceptions=False)


@pytest.fixture
def log(tmp_path: Path) -> Path:
    """A biased euler-sine log whose CSV carries its true orientation (so it is its own reference)."""
    m = simulate.motion("euler-sine", duration_s=8.0, bias_rad_s=BIAS)
    return write_log(tmp_path / "sine.csv", simulate.to_stream(m, source=str(tmp_path / "sine.csv")))


def test_compare_fits_the_bias_and_writes_the_report(tmp_path: Path, log: Path) -> None:
    report_path = tmp_path / "report.json"
    res = _compare(log, "--reference", log, "--bias", "fit", "--report", report_path)
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split()[:2] == ["run", "final°"]
    assert [ln.split()[0] for ln in lines[1:4]] == ["quat/exp/cubic", "matrix/exp/cubic", "euler/rk4/cubic"]
    assert "bias: fitted to the reference" in res.stdout
    report = json.loads(report_path.read_text())
    assert report["schema_version"] == 1
    assert report["bias"]["mode"] == "fit"
    np.testing.assert_allclose(report["bias"]["rad_s"], BIAS, atol=1e-6)
    assert report["reference"]["source"].startswith(f"{log}:")  # the log's own quaternion columns
    assert [r["drift"]["against"] for r in report["runs"]] == ["reference"] * 3
    assert all(r["drift"]["max_deg"] < 0.05 for r in report["runs"])


def test_the_report_records_the_timing_policy(tmp_path: Path, log: Path) -> None:
    default, chosen = tmp_path / "default.json", tmp_path / "chosen.json"
    assert _compare(log, "--runs", "quat", "--report", default).exit_code == 0
    res = _compare(
        log, "--runs", "quat", "--report", chosen, "--gap-factor", "3", "--on-gap", "split",
        "--on-duplicate", "average", "--on-nonfinite", "error", "--on-backwards", "drop", "--full-scale", "34.9",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    from imuprop.options import TimingPolicy

    expected = TimingPolicy()
    assert json.loads(default.read_text())["stream"]["policy"] == {
        "gap_factor": expected.gap_factor,
        "on_backwards": expected.on_backwards,
        "on_duplicate": expected.on_duplicate,
        "on_nonfinite": expected.on_nonfinite,
        "on_gap": expected.on_gap,
        "full_scale_rad_s": None,
    }
    assert json.loads(chosen.read_text())["stream"]["policy"] == {
        "gap_factor": 3.0,
        "on_backwards": "drop",
        "on_duplicate": "average",
        "on_nonfinite": "error",
        "on_gap": "split",
        "full_scale_rad_s": 34.9,
    }


def test_compare_without_bias_correction_warns(log: Path) -> None:
    res = _compare(log, "--reference", log, "--runs", "quat/exp/cubic")
    assert res.exit_code == 0, res.output
    warning = [ln for ln in res.stdout.splitlines() if ln.startswith("WARNING")]
    assert len(warning) == 2
    assert "with no bias correction" in warning[0]
    assert "--bias fit" in warning[1]


def test_compare_without_reference_uses_the_most_accurate_run(tmp_path: Path) -> None:
    m = simulate.motion("euler-sine", duration_s=4.0)
    log = write_log(tmp_path / "gyro.csv", simulate.to_stream(m).replace(reference=None))
    res = _compare(log, "--runs", "quat/exp/zoh,quat/rk4/cubic,euler/rk4/linear")
    assert res.exit_code == 0, res.output
    assert "quat/rk4/cubic *" in res.stdout
    assert "no reference: every run is compared against the most accurate one, quat/rk4/cubic" in res.stdout


def test_compare_writes_a_recording(tmp_path: Path, log: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import pyarrow as pa
    from rerun.chunk import RrdReader

    for var in ("HOME", "XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME", "XDG_STATE_HOME"):
        (tmp_path / var).mkdir()
        monkeypatch.setenv(var, str(tmp_path / var))
    rrd, report_path = tmp_path / "out.rrd", tmp_path / "report.json"
    res = _compare(log, "--reference", log, "--bias", "0.004,-0.012,0.031", "--rrd", rrd, "--report", report_path)
    assert res.exit_code == 0, res.output
    report = json.loads(report_path.read_text())
    drift: dict[str, list[tuple[int, float]]] = {}
    entities = set()
    for chunk in RrdReader(rrd).stream().to_chunks():
        path = chunk.entity_path.lstrip("/")
        entities.add(path)
        batch = chunk.to_record_batch()
        if path.startswith("plots/drift/") and "Scalars:scalars" in batch.schema.names:
            values = batch.column("Scalars:scalars").flatten()
            if pa.types.is_fixed_size_list(values.type) or pa.types.is_list(values.type):
                values = values.flatten()
            stamps = batch.column("stamp").cast(pa.int64()).to_numpy().tolist()
            drift.setdefault(path, []).extend(zip(stamps, values.to_numpy(zero_copy_only=False).tolist(), strict=True))
    names = [f"{r['method']}_{r['solver']}_{r['omega']}" for r in report["runs"]]
    assert names == ["quat_exp_cubic", "matrix_exp_cubic", "euler_rk4_cubic"]
    for name, r in zip(names, report["runs"], strict=True):
        assert {f"world/{name}", f"plots/drift/{name}"} <= entities
        series = [v for _, v in sorted(drift[f"plots/drift/{name}"])]
        assert len(series) == report["stream"]["samples"]  # every sample has a reference value here
        assert max(series) == pytest.approx(r["drift"]["max_deg"], rel=1e-12)
        assert series[-1] == pytest.approx(r["drift"]["final_deg"], rel=1e-12)


def test_compare_error_contract(tmp_path: Path, log: Path) -> None:
    res = _compare(log, "--reference", log, "--time-offset", "1000")
    assert res.exit_code == 1
    assert res.stderr.count("\n") == 1
    assert "expected a reference overlapping the gyro log" in res.stderr
    res = _compare(log, "--runs", "quaternion")
    assert res.exit_code == 1
    assert "unknown method 'quaternion'" in res.stderr
    res = _compare(log, "--method", "quat")
    assert res.exit_code == 2
    for option, target in (("--report", "report.txt"), ("--rrd", "run.txt"), ("--plot", "plot.txt"), ("--report", "")):
        res = _compare(log, option, tmp_path / target)  # a wrong suffix, or a folder: the value is at fault
        assert res.exit_code == 1
        assert res.stderr.count("\n") == 1
        assert str(tmp_path / target) in res.stderr
        assert "expected" in res.stderr
    res = _compare(log, "--reference", log, "--initial", "0,10,0", "--align", "initial")
    assert res.exit_code == 1
    assert "--align none" in res.stderr


def test_forward_solver_alone_runs_with_the_zero_order_hold(tmp_path: Path, log: Path) -> None:
    out = tmp_path / "forward.csv"
    res = CliRunner().invoke(cli, ["integrate", str(log), "--solver", "forward", "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("quat/forward/zoh: ")
    res = _compare(log, "--runs", "quat/forward,euler/forward")
    assert res.exit_code == 0, res.output
    assert [ln.split()[0] for ln in res.stdout.splitlines()[1:3]] == ["quat/forward/zoh", "euler/forward/zoh"]


@pytest.mark.parametrize("text", ["0.1,0.2", "1,2,nan", "median", "1;2;3"])
def test_bad_bias_text_gets_the_library_parsers_message(log: Path, text: str) -> None:
    from imuprop.errors import ConfigError
    from imuprop.options import parse_bias

    with pytest.raises(ConfigError) as expected:
        parse_bias(text)
    res = _compare(log, "--reference", log, "--bias", text)
    assert res.exit_code == 1
    # The CLI says the library's message with the parameter spelled as its flag.
    assert res.stderr == f"Error: --{expected.value}\n"


@pytest.mark.parametrize("offset", ["nan", "inf", "1e30", "ten"])
def test_a_bad_time_offset_is_one_line_exit_1(log: Path, offset: str) -> None:
    res = _compare(log, "--reference", log, "--time-offset", offset)
    assert res.exit_code == 1
    assert res.stderr.count("\n") == 1
    assert f"--time-offset {offset}: expected" in res.stderr


@pytest.mark.parametrize("bound", ["nan", "inf", "1e300", "1e10", "1e-12"])
def test_a_bad_search_bound_is_one_line_exit_1(log: Path, bound: str) -> None:
    res = _compare(log, "--reference", log, "--time-offset", "auto", "--max-time-offset", bound)
    assert res.exit_code == 1
    assert res.stderr.count("\n") == 1
    assert res.stderr.startswith(f"Error: --max-time-offset {float(bound):g}: expected seconds from 1e-09 to 9.223e+09")


def test_time_offset_shifts_the_reference_by_the_exact_nanoseconds(tmp_path: Path) -> None:
    # The reference file is stamped 1234567890.123456789 s after the gyro for the same instant
    # (in float64 seconds that is only good to ~240 ns).
    shift_ns = 1_234_567_890_123_456_789
    m = simulate.motion("euler-sine", duration_s=3.0)
    log = write_log(tmp_path / "gyro.csv", simulate.to_stream(m).replace(reference=None))
    pairs = zip(m.t_ns, m.quat_wxyz.tolist(), strict=True)
    rows = [f"{int(t) + shift_ns},{q[0]!r},{q[1]!r},{q[2]!r},{q[3]!r}" for t, q in pairs]
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(["t_ns,qw,qx,qy,qz", *rows]) + "\n")
    report_path = tmp_path / "r.json"
    offset = "-1234567890.123456789"
    res = _compare(log, "--reference", ref, "--runs", "quat", "--time-offset", offset, "--report", report_path)
    assert res.exit_code == 0, res.output
    report = json.loads(report_path.read_text())
    assert report["reference"]["time_offset_ns"] == -shift_ns
    # every gyro sample falls on a reference row: nothing outside, nothing interpolated
    assert report["reference"]["outside_span"] == 0
    assert report["reference"]["associated"] == len(m)
    assert report["runs"][0]["drift"]["max_deg"] < 1e-5


def test_integrate_says_what_it_bridged_and_nothing_more_on_a_clean_log(tmp_path: Path) -> None:
    m = simulate.motion("coning", duration_s=6.0)
    stream = simulate.to_stream(m)
    keep = np.r_[0:400, 460 : len(m)]
    clean = write_log(tmp_path / "clean.csv", stream)
    assert stream.reference is not None
    truth = OrientationSeries(stream.t_ns[keep], stream.reference.quat_wxyz[keep], source="truth")
    cut = stream.replace(t_ns=stream.t_ns[keep], omega_b=stream.omega_b[keep], reference=truth)
    gappy = write_log(tmp_path / "gappy.csv", cut)
    res = CliRunner().invoke(cli, ["integrate", str(clean), "-o", str(tmp_path / "c.csv")])
    assert res.exit_code == 0, res.output
    assert len(res.stdout.splitlines()) == 1
    res = CliRunner().invoke(cli, ["integrate", str(gappy), "-o", str(tmp_path / "g.csv")])
    assert res.exit_code == 0, res.output
    *said, warning = res.stdout.splitlines()[1:]
    assert said == [
        "data quality:",
        "  gap: 1 event(s), 0.305 s without samples (bridged)",
        "    +1.995 s: no sample for 0.305 s before sample 400: 61 × the median interval 5 ms",
    ]
    # The coning motion during the gap is not in the log: what the run's error gained there is its cause.
    assert warning.startswith("WARNING: quat/exp/cubic ends 5.3° off reference after 6.0 s")
    assert "it grew by +5.3° across the log's 1 bridged gap(s) (0.305 s without samples)" in warning
    assert warning.endswith("--on-gap split starts each segment again from the reference.")
    split = CliRunner().invoke(cli, ["integrate", str(gappy), "-o", str(tmp_path / "s.csv"), "--on-gap", "split"])
    assert split.exit_code == 0, split.output
    assert "WARNING" not in split.stdout


def _events(report_path: Path, kind: str) -> list[dict[str, object]]:
    return [e for e in json.loads(report_path.read_text())["events"] if e["kind"] == kind]


@pytest.mark.realdata
def test_real_gaps_and_saturation_are_printed(realdata: Path, tmp_path: Path) -> None:
    bags = realdata / "ros1-imu_tools"
    report_path = tmp_path / "ardrone.json"
    res = _compare(bags / "ardrone_imu.bag", "--runs", "quat", "--report", report_path)
    assert res.exit_code == 0, res.output
    gaps = _events(report_path, "gap")
    longest = max(gaps, key=lambda e: e["data"]["dt_ns"])  # type: ignore[index]
    assert longest["data"]["dt_ns"] == pytest.approx(1.0e9, rel=0.01)  # type: ignore[index]  # "gaps up to 1.0 s"
    assert f"  gap: {len(gaps)} event(s)" in res.stdout
    assert f": {longest['detail']}" in res.stdout  # the largest first
    report_path = tmp_path / "sparkfun.json"
    res = CliRunner().invoke(
        cli, ["integrate", str(bags / "sparkfun_razor.bag"), "--report", str(report_path)], catch_exceptions=False
    )
    assert res.exit_code == 0, res.output
    saturated = _events(report_path, "saturation")
    assert saturated
    assert f"  saturation: {len(saturated)} event(s)" in res.stdout
    assert "full scale ±39.785" in res.stdout  # the sensor's documented full scale


def test_world_frame_rates_through_the_command_line(tmp_path: Path) -> None:
    log = tmp_path / "world.csv"
    made = CliRunner().invoke(
        cli, ["simulate", "coning", "-o", str(log), "--duration", "4", "--param", "frame=world",
              "--param", "bias_rad_s=0.004,-0.012,0.031"],
    )  # fmt: skip
    assert made.exit_code == 0, made.output
    world, body, fitted = tmp_path / "world.json", tmp_path / "body.json", tmp_path / "fitted.json"
    given = ",".join(map(str, BIAS))
    res = _compare(log, "--reference", log, "--omega-frame", "world", "--bias", given, "--report", world)
    assert res.exit_code == 0, res.output
    assert all(r["drift"]["max_deg"] < 1e-5 for r in json.loads(world.read_text())["runs"])
    # the same rates taken as body rates: the coning body is tilted from the world axes, so ω_b ≠ ω_i
    assert _compare(log, "--reference", log, "--bias", given, "--report", body).exit_code == 0
    assert all(r["drift"]["max_deg"] > 1.0 for r in json.loads(body.read_text())["runs"])
    # the fit integrates in the world frame too and finds the world-frame bias that was added
    res = _compare(log, "--reference", log, "--omega-frame", "world", "--bias", "fit", "--report", fitted)
    assert res.exit_code == 0, res.output
    np.testing.assert_allclose(json.loads(fitted.read_text())["bias"]["rad_s"], BIAS, atol=1e-6)


def _odometry_bag(path: Path, m: simulate.SimulatedMotion, every: int) -> None:
    """A ROS 1 bag written with rosbags: /imu (no orientation) and /odom, the truth at every ``every``-th stamp."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    t = store.types

    def header(i: int, k: int) -> MsgType:
        stamp = t["builtin_interfaces/msg/Time"](sec=int(m.t_ns[i] // 10**9), nanosec=int(m.t_ns[i] % 10**9))
        return t["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id="odom")

    def vec(v: NDArray[np.float64]) -> MsgType:
        return t["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    imu_type, odom_type = "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry"
    no_orientation = np.zeros(9)
    no_orientation[0] = -1.0
    with Writer(path) as w:
        imu = w.add_connection("/imu", imu_type, typestore=store)
        odom = w.add_connection("/odom", odom_type, typestore=store)
        for i in range(len(m)):
            msg = t[imu_type](
                header=header(i, i),
                orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
                orientation_covariance=no_orientation,
                angular_velocity=vec(m.omega_b[i]),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=vec(np.zeros(3)),
                linear_acceleration_covariance=np.zeros(9),
            )
            w.write(imu, int(m.t_ns[i]) + 1000, bytes(store.serialize_ros1(msg, imu_type)))
            if i % every:
                continue
            q = m.quat_wxyz[i]
            pose = t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                orientation=t["geometry_msgs/msg/Quaternion"](x=q[1], y=q[2], z=q[3], w=q[0]),
            )
            twist = t["geometry_msgs/msg/Twist"](linear=vec(np.zeros(3)), angular=vec(np.zeros(3)))
            msg = t[odom_type](
                header=header(i, i // every),
                child_frame_id="base_link",
                pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
            )
            w.write(odom, int(m.t_ns[i]) + 2000, bytes(store.serialize_ros1(msg, odom_type)))


def test_an_odometry_topic_is_the_reference(tmp_path: Path) -> None:
    m = simulate.motion("euler-sine", duration_s=4.0, bias_rad_s=BIAS)
    bag = tmp_path / "odom.bag"
    _odometry_bag(bag, m, every=4)  # 50 Hz odometry beside the 200 Hz gyro
    # the same rows as a CSV file: read by another path, they must give the same comparison
    rows = np.arange(0, len(m), 4)
    table = tmp_path / "odom.csv"
    lines = [f"{int(m.t_ns[i])},{','.join(repr(float(v)) for v in m.quat_wxyz[i])}" for i in rows]
    table.write_text("\n".join(["t_ns,qw,qx,qy,qz", *lines]) + "\n")
    reports = {}
    for name, ref in (("topic", "/odom"), ("file", table)):
        report_path = tmp_path / f"{name}.json"
        res = _compare(bag, "--topic", "/imu", "--reference", ref, "--bias", "fit", "--report", report_path)
        assert res.exit_code == 0, res.output
        reports[name] = json.loads(report_path.read_text())
    report = reports["topic"]
    assert report["input"]["topic"] == "/imu"
    assert report["reference"]["source"] == f"{bag}:/odom"
    assert report["reference"]["samples"] == rows.size
    assert report["reference"]["outside_span"] == len(m) - 1 - rows[-1]
    assert report["bias"] == reports["file"]["bias"]
    assert [r["drift"] for r in report["runs"]] == [r["drift"] for r in reports["file"]["runs"]]
    # slerp between rows 20 ms apart misses the motion's curvature: the fit lands near, not on, the bias
    np.testing.assert_allclose(report["bias"]["rad_s"], BIAS, atol=1e-4)
    assert all(r["drift"]["max_deg"] < 0.05 for r in report["runs"])


@pytest.mark.realdata
def test_compare_euroc_excerpt_with_fitted_bias(realdata: Path, tmp_path: Path) -> None:
    euroc = realdata / "euroc-v1_02"
    report_path = tmp_path / "euroc.json"
    res = _compare(
        euroc / "imu_excerpt/mav0/imu0/data.csv",
        "--reference",
        euroc / "groundtruth/V102_groundtruth.csv",
        "--bias",
        "fit",
        "--report",
        report_path,
    )
    assert res.exit_code == 0, res.output
    report = json.loads(report_path.read_text())
    quat = report["runs"][0]
    assert quat["method"] == "quat"
    assert quat["drift"]["max_deg"] <= 0.45
    assert report["reference"]["outside_span"] == 200  # the first second precedes the ground truth
