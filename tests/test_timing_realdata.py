"""Timing and data-quality checks on the real recordings and their documented facts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import as_imu_message
from numpy.typing import NDArray

import imuprop
from imuprop.cli import cli
from imuprop.model import Event, GyroStream
from imuprop.options import TimingPolicy
from imuprop.quality import detect, repair, saturation_runs, summarize, tilt_consistency

pytestmark = pytest.mark.realdata

BAGS = "ros1-imu_tools"
XIO = "x-io-fusion/sensor_data.csv"


def by_kind(events: list[Event], kind: str) -> list[Event]:
    return [e for e in events if e.kind == kind]


def deserialized(path: Path, topic: str) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Header stamps and angular velocity by rosbags' own deserializer, message by message."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    stamps, omega = [], []
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS1_NOETIC)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = as_imu_message(reader.deserialize(raw, conn.msgtype))
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            omega.append((msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z))
    return np.array(stamps, dtype=np.int64), np.array(omega)


@pytest.fixture(scope="module")
def ardrone(realdata: Path) -> GyroStream:
    return imuprop.read(realdata / BAGS / "ardrone_imu.bag")


@pytest.fixture(scope="module")
def sparkfun(realdata: Path) -> GyroStream:
    return imuprop.read(realdata / BAGS / "sparkfun_razor.bag")


def test_ardrone_gaps_up_to_one_second(ardrone: GyroStream, realdata: Path) -> None:
    events = detect(ardrone)
    gaps = by_kind(events, "gap")
    # Independently: the deserializer's stamps, intervals above 5 × their median.
    t, _ = deserialized(realdata / BAGS / "ardrone_imu.bag", "/ardrone/imu")
    dt = np.diff(t)
    med = np.median(dt)
    expected = np.flatnonzero(dt > 5 * med)
    assert [e.data["index"] for e in gaps] == (expected + 1).tolist()
    assert [(e.t0_ns, e.t1_ns) for e in gaps] == [(int(t[i]), int(t[i + 1])) for i in expected]
    longest = max(e.data["dt_ns"] for e in gaps)
    assert 0.99e9 < longest < 1.01e9  # README: gaps up to 1.0 s
    assert all(e.data["factor"] > 5 for e in gaps)
    assert not by_kind(events, "saturation")
    assert not by_kind(events, "units")
    assert not by_kind(events, "duplicate")
    assert not by_kind(events, "backwards")
    summary = summarize(ardrone, events)
    assert summary.gaps == len(gaps)
    assert summary.rate_hz == pytest.approx(50.0, rel=0.01)  # README: 50 Hz


def test_ardrone_split_policy_and_gap_error(ardrone: GyroStream) -> None:
    repaired, events = repair(ardrone, TimingPolicy(on_gap="split"))
    assert len(repaired) == len(ardrone)
    assert {e.data["action"] for e in by_kind(events, "gap")} == {"split"}
    first = by_kind(detect(ardrone), "gap")[0]
    i = first.data["index"]
    with pytest.raises(imuprop.errors.TimingError, match=rf"sample {i} \(t_ns={int(ardrone.t_ns[i])}\)"):
        repair(ardrone, TimingPolicy(on_gap="error"))


def test_sparkfun_saturates_at_its_full_scale(sparkfun: GyroStream, realdata: Path) -> None:
    events = detect(sparkfun)
    sat = by_kind(events, "saturation")
    assert sat, "the sparkfun bag clips at ±39.785 rad/s"
    assert {e.data["axis"] for e in sat} == {"y"}
    for e in sat:
        assert abs(e.data["value_rad_s"]) == pytest.approx(39.785, abs=2e-3)  # README: ±39.785 rad/s
        assert e.data["full_scale_from"] == "codes"  # ±32768 steps of 1/14.375 °/s; each clip lasts one sample
    # Independently: every deserialized sample at |ω_y| ≥ 39.78 rad/s is in a saturation event.
    _, omega = deserialized(realdata / BAGS / "sparkfun_razor.bag", "/imu/data_raw")
    clipped = np.flatnonzero(np.abs(omega[:, 1]) >= 39.78).tolist()
    flagged = sorted(i for e in sat for i in range(e.data["index"], e.data["index"] + e.data["count"]))
    assert flagged == clipped
    assert summarize(sparkfun, events).saturated == len(clipped)
    assert not by_kind(events, "gap")  # README: dt 11.8–18.3 ms
    assert not by_kind(events, "units")  # rad/s, peaks at its full scale, p99 far below 35 rad/s


def test_xio_csv_reports_jitter_but_no_gap(realdata: Path) -> None:
    stream = imuprop.read(realdata / XIO)
    events = detect(stream)
    assert [e.kind for e in events] == ["jitter"]
    summary = summarize(stream, events)
    # README: ~99 Hz median, dt 7.6–30 ms.
    assert summary.rate_hz == pytest.approx(99.2, abs=0.1)
    assert 7.5e6 < summary.dt_min_ns < 7.7e6
    assert 29.9e6 < summary.dt_max_ns < 30.5e6
    jitter = summary.jitter
    assert jitter["p1_ns"] < 0.8 * jitter["p50_ns"]
    assert jitter["off_median_fraction"] > 0.01


def test_xio_deg_per_s_read_as_rad_per_s_is_flagged(realdata: Path, tmp_path: Path) -> None:
    text = (realdata / XIO).read_text(encoding="utf-8")
    header, _, body = text.partition("\n")
    assert header.count("(deg/s)") == 3
    relabelled = tmp_path / "sensor_data_rad.csv"
    relabelled.write_text(header.replace("(deg/s)", "(rad/s)") + "\n" + body, encoding="utf-8")
    wrong = imuprop.read(relabelled)
    units = by_kind(detect(wrong), "units")
    assert len(units) == 1
    assert units[0].data["suspected"] == "deg/s"
    assert units[0].data["p99_abs_omega_rad_s"] > 150  # README: |ω| up to 365 deg/s
    # Read with its real unit, the same numbers raise nothing.
    assert not by_kind(detect(imuprop.read(realdata / XIO)), "units")


def test_xio_rad_per_s_numbers_under_a_deg_per_s_header_are_flagged(realdata: Path, tmp_path: Path) -> None:
    xio = realdata / XIO
    header = xio.read_text(encoding="utf-8").partition("\n")[0]
    table = np.loadtxt(xio, delimiter=",", skiprows=1)
    table[:, 1:4] = np.radians(table[:, 1:4])  # the numbers now rad/s, the header still says deg/s
    mislabelled = tmp_path / "sensor_data_radnumbers.csv"
    with mislabelled.open("w", encoding="utf-8") as fh:
        fh.write(header + "\n")
        for row in table.tolist():
            fh.write(",".join(repr(v) for v in row) + "\n")
    units = by_kind(detect(imuprop.read(mislabelled)), "units")
    assert len(units) == 1
    assert units[0].data["suspected"] == "rad/s"
    # Read right, the gyro turns at least as far as the accelerometer tilts (path length ≥ angle);
    # read as deg/s, every path length shrinks by exactly π/180.
    right = imuprop.read(xio)
    assert right.accel is not None
    expected = tilt_consistency(right.t_ns, right.omega_b, right.accel)
    assert expected is not None
    assert expected["median_ratio"] > 1.0
    assert units[0].data["median_ratio"] == pytest.approx(expected["median_ratio"] * np.pi / 180, rel=1e-6)


def test_clean_recordings_have_no_gap_or_units_events(realdata: Path) -> None:
    euroc = imuprop.read(realdata / "euroc-v1_02/imu_excerpt/mav0/imu0/data.csv")
    assert detect(euroc) == []  # README: 200 Hz, 7 999 rows
    phidgets = imuprop.read(realdata / BAGS / "phidgets_imu_upside_down.bag")
    assert [e.kind for e in detect(phidgets)] == ["jitter"]


def test_euroc_peaks_are_not_saturation(realdata: Path, tmp_path: Path) -> None:
    path = realdata / "euroc-v1_02/imu_excerpt/mav0/imu0/data.csv"
    res = CliRunner().invoke(cli, ["info", str(path), "--json", "-"])
    assert res.exit_code == 0, res.output
    found = json.loads(res.output)
    assert found["stream"]["saturated"] == 0
    assert not [e for e in found["streams"][0]["events"] if e["kind"] == "saturation"]
    # The V1_01 pattern on this log: its largest |ω_z| reached again at a second, separate sample.
    euroc = imuprop.read(path)
    omega = euroc.omega_b.copy()
    z = np.abs(omega[:, 2])
    first = int(np.argmax(z))
    second = (first + len(z) // 2) % len(z)
    omega[second, 2] = omega[first, 2]
    assert not saturation_runs(omega)
    # With the full scale given, both samples are saturated.
    given = saturation_runs(omega, full_scale_rad_s=float(z[first]))
    assert sorted(r.start for r in given) == sorted([first, second])


def test_cli_error_policy_exits_1_naming_the_first_duplicate(realdata: Path, tmp_path: Path) -> None:
    lines = (realdata / "euroc-v1_02/imu_excerpt/mav0/imu0/data.csv").read_text(encoding="utf-8").splitlines()
    header, rows = lines[0], lines[1:]
    rows.insert(11, rows[10])  # row 10 (sample 10) recorded twice
    log = tmp_path / "dup.csv"
    log.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    stamp = rows[10].split(",")[0]
    out = tmp_path / "out.csv"
    result = CliRunner().invoke(cli, ["integrate", str(log), "-o", str(out), "--on-duplicate", "error"])
    assert result.exit_code == 1, result.output
    message = result.output.strip().splitlines()
    assert len(message) == 1
    assert f"sample 11 (t_ns={stamp})" in message[0]
    assert "Traceback" not in result.output
    ok = CliRunner().invoke(cli, ["integrate", str(log), "-o", str(out)])  # default: drop
    assert ok.exit_code == 0, ok.output
    assert out.is_file()
