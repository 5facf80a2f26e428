"""The PX4 ULog reader: against pyulog's own arrays, on the real sample log and on logs built byte by byte."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import Terminal
from numpy.typing import NDArray
from ulog_bytes import SENSOR_COMBINED, SENSOR_GYRO, VEHICLE_ATTITUDE, VEHICLE_IMU, ULogBuilder, sensor_gyro_log

import imuprop
from imuprop.cli import cli
from imuprop.errors import ConfigError, InputError

OMEGA = np.array([0.1, -0.2, 0.3])  # rad/s, constant
DT_US = 4000


def attitude(t_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """q(t) = exp(ω t / 2) for the constant body rate ``OMEGA`` from the identity, w first."""
    rate = float(np.linalg.norm(OMEGA))
    half = 0.5 * rate * t_s
    return np.column_stack([np.cos(half), np.outer(np.sin(half), OMEGA / rate)])


def gyro_log(path: Path, n: int = 1000, *, instances: int = 0, combined: bool = True) -> Path:
    """A log of ``sensor_combined`` (constant ``OMEGA``), ``vehicle_attitude`` (its exact attitude) and
    ``instances`` instances of ``sensor_gyro`` (instance k: ω + k, ``timestamp_sample`` 300 µs earlier)."""
    b = ULogBuilder(start_us=1_000_000)
    b.format("sensor_combined", SENSOR_COMBINED)
    b.format("sensor_gyro", SENSOR_GYRO)
    b.format("vehicle_attitude", VEHICLE_ATTITUDE)
    b.info("ver_hw", "TEST_BOARD_V1")
    b.info("sys_name", "PX4")
    b.info("ver_sw", "0123abcd")
    if combined:
        b.subscribe("sensor_combined", 0, 1, SENSOR_COMBINED)
    b.subscribe("vehicle_attitude", 0, 2, VEHICLE_ATTITUDE)
    for k in range(instances):
        b.subscribe("sensor_gyro", k, 10 + k, SENSOR_GYRO)
    t0 = 2_000_000
    for i in range(n):
        t = t0 + i * DT_US
        if combined:
            b.sample(1, t, *OMEGA, DT_US * 1e-6)
        for k in range(instances):
            b.sample(10 + k, t + 1, t - 300, *(OMEGA + k))
        if i % 2 == 0:
            b.sample(2, t, *attitude(np.array([(t - t0) * 1e-6]))[0])
    return b.write(path)


def run_cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.output


# --- the real sample log ------------------------------------------------------


@pytest.mark.realdata
def test_sample_sensor_combined_is_pyulogs_arrays_bit_for_bit(realdata: Path) -> None:
    from pyulog import ULog

    path = realdata / "px4-ulog" / "sample.ulg"
    stream = imuprop.read(path)
    own = ULog(str(path)).get_dataset("sensor_combined")
    assert stream.format == "ulog"
    assert stream.topic == "sensor_combined"
    assert len(stream) == 17070
    assert stream.t_ns.dtype == np.int64
    np.testing.assert_array_equal(stream.t_ns, own.data["timestamp"].astype(np.int64) * 1000)
    for k in range(3):
        assert np.array_equal(stream.omega_b[:, k], own.data[f"gyro_rad[{k}]"].astype(np.float64))
    # The reference is vehicle_attitude.q (w, x, y, z), normalised from float32.
    ref = stream.reference
    assert ref is not None
    assert len(ref) == 6461
    att = ULog(str(path)).get_dataset("vehicle_attitude")
    q = np.column_stack([att.data[f"q[{k}]"].astype(np.float64) for k in range(4)])
    np.testing.assert_allclose(ref.quat_wxyz, q / np.linalg.norm(q, axis=1, keepdims=True), rtol=0, atol=1e-15)
    dropouts = [e for e in stream.events if e.kind == "dropout"]
    assert len(dropouts) == 4
    assert sum(e.data["duration_ms"] for e in dropouts) == 119


@pytest.mark.realdata
def test_sample_compare_needs_no_options_and_drift_is_finite(realdata: Path, tmp_path: Path) -> None:
    path = realdata / "px4-ulog" / "sample.ulg"
    code, out = run_cli("compare", str(path), "--bias", "fit", "--report", str(tmp_path / "r.json"))
    assert code == 0, out
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["input"]["format"] == "ulog"
    assert report["drift_against"] == "reference"
    finals = [r["drift"]["final_deg"] for r in report["runs"]]
    assert all(np.isfinite(finals))
    # The figure the README states for this log.
    assert finals[0] == pytest.approx(0.675, abs=0.001)
    assert sum(e["kind"] == "dropout" for e in report["events"]) == 4


@pytest.mark.realdata
def test_sample_info_shows_hardware_and_software(realdata: Path) -> None:
    code, out = run_cli("info", str(realdata / "px4-ulog" / "sample.ulg"))
    assert code == 0, out
    assert "hardware:         AUAV_X21" in out
    assert "software:         fd483321a5cf50ead91164356d15aa474643aa73" in out
    assert "sensor_combined" in out
    assert "vehicle_attitude" in out


# --- logs built byte by byte -------------------------------------------------------


def test_built_log_reads_exact_stamps_values_and_reference(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "a.ulg", 100)
    stream = imuprop.read(path)
    assert stream.topic == "sensor_combined"
    np.testing.assert_array_equal(stream.t_ns, (2_000_000 + DT_US * np.arange(100)) * 1000)
    np.testing.assert_array_equal(stream.omega_b, np.tile(OMEGA.astype(np.float32).astype(np.float64), (100, 1)))
    assert stream.reference is not None
    assert len(stream.reference) == 50
    assert stream.meta["log_info"] == {"system": "PX4", "hardware": "TEST_BOARD_V1", "software": "0123abcd"}


def test_built_log_compares_against_its_attitude_with_no_options(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "a.ulg", 1000)
    code, out = run_cli("compare", str(path), "--report", str(tmp_path / "r.json"))
    assert code == 0, out
    report = json.loads((tmp_path / "r.json").read_text())
    # Exact rates and their exact attitude (stored as float32): nothing but float32 rounding.
    assert max(r["drift"]["max_deg"] for r in report["runs"]) < 1e-3
    code, out = run_cli("compare", str(path), "--reference", "vehicle_attitude", "--report", str(tmp_path / "t.json"))
    assert code == 0, out
    assert json.loads((tmp_path / "t.json").read_text())["runs"][0]["drift"]["max_deg"] < 1e-3


def test_instances_are_listed_and_chosen(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "m.ulg", 50, instances=2, combined=False)
    with pytest.raises(InputError) as err:
        imuprop.read(path)
    msg = str(err.value)
    assert "found 2 gyro topics" in msg
    assert "sensor_gyro:0 (50 messages, 250.0 Hz)" in msg
    assert "sensor_gyro:1 (50 messages, 250.0 Hz)" in msg
    with pytest.raises(InputError, match=r"topic sensor_gyro has 2 instances: sensor_gyro:0 \(50 messages"):
        imuprop.read(path, topic="sensor_gyro")
    one = imuprop.read(path, topic="sensor_gyro:1")
    assert one.topic == "sensor_gyro:1"
    np.testing.assert_array_equal(one.omega_b[0], (OMEGA + 1).astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(one.t_ns, (2_000_001 + DT_US * np.arange(50)) * 1000)
    # timestamp_sample through time_source='header'; the other clock is kept.
    sampled = imuprop.read(path, topic="sensor_gyro:1", time_source="header")
    np.testing.assert_array_equal(sampled.t_ns, (2_000_000 - 300 + DT_US * np.arange(50)) * 1000)
    assert sampled.alt_t_ns is not None
    np.testing.assert_array_equal(sampled.alt_t_ns, one.t_ns)
    with pytest.raises(InputError, match="expected topic 'sensor_gyro:7', found sensor_gyro:0"):
        imuprop.read(path, topic="sensor_gyro:7")
    with pytest.raises(InputError, match="topic vehicle_attitude: expected one of sensor_combined"):
        imuprop.read(path, topic="vehicle_attitude")


def test_sensor_combined_is_chosen_beside_other_gyro_topics(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "c.ulg", 20, instances=2)
    assert imuprop.read(path).topic == "sensor_combined"
    code, out = run_cli("compare", str(path), "--topic", "sensor_gyro", "--time-source", "header")
    assert code == 1
    assert out.startswith("Error: ")
    assert out.count("\n") == 1
    assert "sensor_gyro:1 (20 messages" in out


def test_timestamp_sample_missing_is_one_line(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "a.ulg", 20)
    with pytest.raises(InputError, match="lacks; expected time_source='log'"):
        imuprop.read(path, time_source="header")
    code, out = run_cli("compare", str(path), "--time-source", "header")
    assert code == 1
    assert out.count("\n") == 1
    assert "--time-source log" in out


@pytest.mark.parametrize(("ms", "said"), [(35, "dropped 35 ms of data"), (0, "dropped under 1 ms of data")])
def test_dropout_becomes_event(tmp_path: Path, ms: int, said: str) -> None:
    # A dropout message counts whole milliseconds: 0 is a loss shorter than one.
    stream = imuprop.read(sensor_gyro_log(10, dropouts={4: ms}).write(tmp_path / "d.ulg"))
    (event,) = stream.events
    assert event.kind == "dropout"
    assert event.data["duration_ms"] == ms
    assert event.t0_ns == (1000 + 4000 * 4) * 1000
    assert said in event.detail


def test_cut_file_gives_truncated_event(tmp_path: Path) -> None:
    whole = gyro_log(tmp_path / "a.ulg", 100).read_bytes()
    cut = tmp_path / "cut.ulg"
    cut.write_bytes(whole[:-7])  # inside the last message
    stream = imuprop.read(cut)
    full = imuprop.read(tmp_path / "a.ulg")
    truncated = [e for e in stream.events if e.kind == "truncated"]
    assert len(truncated) == 1
    assert f"ends at byte {len(whole) - 7} inside a message" in truncated[0].detail
    assert "it was cut short" in truncated[0].detail
    assert len(stream) in (99, 100)  # the last sample of sensor_combined, or of vehicle_attitude, is the one cut
    np.testing.assert_array_equal(stream.t_ns, full.t_ns[: len(stream)])
    assert not [e for e in full.events if e.kind == "truncated"]


def test_corrupted_message_gives_corrupt_event(tmp_path: Path) -> None:
    stream = imuprop.read(sensor_gyro_log(20, short_after=(9,)).write(tmp_path / "bad.ulg"))
    (event,) = [e for e in stream.events if e.kind == "corrupt"]
    assert event.data["count"] == 1
    assert event.data["log_t0_ns"] == (1000 + 4000 * 9) * 1000  # after the last good message
    assert len(stream) == 20
    code, out = run_cli("info", str(tmp_path / "bad.ulg"))
    assert code == 0
    assert "corrupt: " in out
    assert "1 corrupted message(s)" in out


def test_not_a_ulog_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "x.ulg"
    bad.write_bytes(b"not a ulog file at all, just text")
    with pytest.raises(InputError, match="expected a PX4 ULog file, found Invalid file format"):
        imuprop.read(bad)
    code, out = run_cli("compare", str(bad))
    assert code == 1
    assert out.count("\n") == 1
    early = tmp_path / "early.ulg"
    early.write_bytes(gyro_log(tmp_path / "a.ulg", 10).read_bytes()[:60])  # inside the definitions
    with pytest.raises(InputError, match=r"expected logged data, found none before the file ends at byte 60"):
        imuprop.read(early)
    header_only = tmp_path / "empty.ulg"
    header_only.write_bytes(ULogBuilder().bytes())
    with pytest.raises(InputError, match="expected a gyro topic"):
        imuprop.read(header_only)


def test_csv_options_and_gyro_unit_are_refused(tmp_path: Path) -> None:
    path = gyro_log(tmp_path / "a.ulg", 10)
    with pytest.raises(ConfigError, match="applies to CSV logs only"):
        imuprop.read(path, time_col="t")
    with pytest.raises(ConfigError, match="PX4 logs ω in rad/s"):
        imuprop.read(path, gyro_unit="deg/s")


def test_vehicle_angular_velocity_reads_its_xyz(tmp_path: Path) -> None:
    fields = [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz")]
    b = ULogBuilder()
    b.format("vehicle_angular_velocity", fields)
    b.subscribe("vehicle_angular_velocity", 0, 3, fields)
    for i in range(30):
        b.sample(3, 10_000 + 5000 * i, 9_000 + 5000 * i, 0.5, -0.25, float(i))
    stream = imuprop.read(b.write(tmp_path / "v.ulg"))  # the only gyro topic: chosen
    assert stream.topic == "vehicle_angular_velocity"
    np.testing.assert_array_equal(stream.omega_b[:, 2], np.arange(30.0))
    np.testing.assert_array_equal(stream.omega_b[:, :2], np.tile([0.5, -0.25], (30, 1)))
    assert stream.reference is None
    assert stream.accel is None
    sampled = imuprop.read(tmp_path / "v.ulg", time_source="header")
    np.testing.assert_array_equal(sampled.t_ns, (9_000 + 5000 * np.arange(30)) * 1000)


def test_info_shows_the_release_version(tmp_path: Path) -> None:
    b = ULogBuilder()
    b.format("sensor_gyro", SENSOR_GYRO)
    b.info("ver_hw", "PX4_FMU_V5")
    b.info_uint32("ver_sw_release", 0x010E02FF)  # v1.14.2, a release
    b.subscribe("sensor_gyro", 0, 0, SENSOR_GYRO)
    for i in range(5):
        b.sample(0, 1000 + 4000 * i, 900 + 4000 * i, 0.0, 0.0, 0.1)
    code, out = run_cli("info", str(b.write(tmp_path / "r.ulg")), "--json", "-")
    assert code == 0, out
    assert json.loads(out)["log_info"] == {"hardware": "PX4_FMU_V5", "software release": "v1.14.2"}


def test_vehicle_imu_delta_angles_are_integrated_as_increments(tmp_path: Path) -> None:
    """vehicle_imu holds ∫ω dt over delta_angle_dt: read as increments, with the coning correction by default."""
    from imuprop import simulate as sim

    m = sim.motion("coning", rate_hz=250.0, duration_s=4.0, half_angle_deg=20.0, coning_rate_rad_s=10.0)
    dtheta = sim.delta_angles(m).astype(np.float32)
    t_us = 1_000_000 + (m.t_ns - m.t_ns[0]) // 1000
    b = ULogBuilder()
    b.format("vehicle_imu", VEHICLE_IMU)
    b.format("vehicle_attitude", VEHICLE_ATTITUDE)
    b.subscribe("vehicle_imu", 0, 0, VEHICLE_IMU)
    b.subscribe("vehicle_attitude", 0, 1, VEHICLE_ATTITUDE)
    for k in range(len(m)):
        b.sample(0, int(t_us[k]) + 300, int(t_us[k]), *dtheta[k], 0.0, 0.0, -0.04, 4000, 4000)
        b.sample(1, int(t_us[k]), *m.quat_wxyz[k])  # the attitude of the sample instant
    log = b.write(tmp_path / "imu.ulg")
    stream = imuprop.read(log, time_source="header")
    assert stream.topic == "vehicle_imu"
    assert stream.dtheta_b is not None
    np.testing.assert_array_equal(stream.dtheta_b, dtheta.astype(np.float64))
    np.testing.assert_array_equal(stream.t_ns, t_us * 1000)
    np.testing.assert_allclose(stream.omega_b, dtheta / 4e-3, rtol=1e-6)  # over the stated delta_angle_dt
    code, out = run_cli("compare", str(log), "--time-source", "header", "--runs", "quat/exp/delta,quat/exp/coning")
    assert code == 0, out
    final = {line.split()[0]: float(line.split()[1]) for line in out.splitlines() if line.startswith("quat/")}
    assert final["quat/exp/delta"] > 0.02
    assert final["quat/exp/coning"] < final["quat/exp/delta"] / 100


def test_reading_a_log_draws_a_bar_that_ends_full(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, terminal: Terminal
) -> None:
    from imuprop.readers import ulog

    path = gyro_log(tmp_path / "flight.ulg", 5000)
    monkeypatch.setattr(ulog, "BAR_STEP_BYTES", 4096)
    for enabled in (True, False):
        terminal.clear()
        stream = imuprop.read(path, progress=enabled)
        assert len(stream) == 5000
        drawn = terminal.draws()
        if not enabled:
            assert drawn == []
            continue
        assert all(d.startswith("reading flight.ulg [") for d in drawn)
        shares = [terminal.share(d) for d in drawn]
        assert len(shares) > 3  # drawn as pyulog went through the file
        assert shares == sorted(shares)
        assert shares[-1] == 100
