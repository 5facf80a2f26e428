"""``imuprop info``: the topic table and the report's stream block, for bags, MCAP and CSV."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import Terminal

from imuprop.cli import cli
from imuprop.info import build_info, render
from imuprop.model import GyroStream
from imuprop.progress import Progress
from imuprop.simulate.bag import FillerTopic, ImuTopic, write_bag

STREAM_KEYS = {
    "samples",
    "t0_ns",
    "t1_ns",
    "duration_s",
    "rate_hz",
    "dt_ns",
    "gaps",
    "duplicates",
    "backwards",
    "nonfinite",
    "saturated",
}


def _gappy(n: int = 1000) -> GyroStream:
    t = 10**18 + np.arange(n, dtype=np.int64) * 5_000_000
    t[500:] += 1_000_000_000  # one 1 s gap
    omega = np.zeros((n, 3))
    omega[:, 2] = np.linspace(0.5, 2.0, n)
    return GyroStream(t_ns=t, omega_b=omega, source="t", format="sim", frame_id="imu", alt_t_ns=t + 2_000_000)


def test_bag_info_json_block_from_the_command_line(tmp_path: Path) -> None:
    path = write_bag(
        tmp_path / "log.bag", [ImuTopic("/imu", _gappy())], filler=FillerTopic(payload_bytes=100, every=10)
    )
    out = tmp_path / "info.json"
    result = CliRunner().invoke(cli, ["info", str(path), "--json", str(out)])
    assert result.exit_code == 0, result.output
    info = json.loads(out.read_text())
    assert info["schema_version"] == 1
    assert info["input"] == {"path": str(path), "format": "ros1", "topic": "/imu", "time_source": "header"}
    assert {t["name"]: (t["type"], t["count"]) for t in info["topics"]} == {
        "/imu": ("sensor_msgs/Imu", 1000),  # a ROS 1 bag: ROS 1 spelling
        "/camera/image_raw": ("sensor_msgs/Image", 100),
    }
    block = info["stream"]
    assert set(block) >= STREAM_KEYS
    assert block["samples"] == 1000
    assert block["dt_ns"] == {"min": 5_000_000, "median": 5_000_000, "max": 1_005_000_000}
    assert block["rate_hz"] == pytest.approx(200.0)
    assert block["gaps"] == 1
    assert block["duration_s"] == pytest.approx(999 * 0.005 + 1.0)
    entry = info["streams"][0]
    assert entry["omega_abs_rad_s"]["min"] == pytest.approx(0.5)
    assert entry["omega_abs_rad_s"]["max"] == pytest.approx(2.0)
    assert entry["reference"] is None
    assert entry["record_minus_header_ns"]["median"] == 2_000_000


def test_json_to_stdout_and_the_table(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "log.mcap", _gappy())
    result = CliRunner().invoke(cli, ["info", str(path), "--json", "-"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["stream"]["gaps"] == 1
    table = CliRunner().invoke(cli, ["info", str(path), "--time-source", "log"])
    assert table.exit_code == 0, table.output
    assert "/imu/data" in table.output
    assert "gaps 1" in table.output
    assert "time source: log" in table.output


def test_several_imu_topics_each_get_a_block(tmp_path: Path) -> None:
    a, b = _gappy(300), _gappy(200)
    path = write_bag(tmp_path / "bag", [ImuTopic("/a", a), ImuTopic("/b", b)])
    info = build_info(path)
    assert [s["topic"] for s in info["streams"]] == ["/a", "/b"]
    assert [s["stream"]["samples"] for s in info["streams"]] == [300, 200]
    assert "stream" not in info  # no single block when there are several
    only = build_info(path, topic="/b")
    assert only["stream"]["samples"] == 200


def test_realdata_bags_and_csv(realdata: Path) -> None:
    info = build_info(realdata / "ros1-imu_tools" / "ardrone_imu.bag")
    assert {t["name"] for t in info["topics"]} == {"/ardrone/imu", "/ardrone/mag"}
    block = info["stream"]
    assert block["samples"] == 4308
    assert block["rate_hz"] == pytest.approx(50.0, rel=0.01)
    assert block["gaps"] > 0
    assert block["dt_ns"]["max"] == pytest.approx(1.0e9, rel=0.01)
    assert info["streams"][0]["reference"]["samples"] == 4308
    phidgets = build_info(realdata / "ros2-imu_tools" / "phidgets_imu_upside_down_mcap")
    assert phidgets["stream"]["samples"] == 13964
    assert phidgets["streams"][0]["reference"] is None
    sparkfun = build_info(realdata / "ros1-imu_tools" / "sparkfun_razor.bag")
    assert sparkfun["stream"]["saturated"] > 0
    assert sparkfun["streams"][0]["omega_abs_rad_s"]["max"] > 39.785
    csv = build_info(realdata / "x-io-fusion" / "sensor_data.csv")
    assert csv["input"]["format"] == "csv"
    assert csv["table"]["gyro"]["unit"] == "deg/s"
    assert csv["stream"]["samples"] == 13514
    text = render(csv)
    assert "Gyroscope X (deg/s)" in text
    assert "deg/s" in text


def test_info_errors_exit_1(tmp_path: Path) -> None:
    folder = tmp_path / "empty"
    folder.mkdir()
    result = CliRunner().invoke(cli, ["info", str(folder)])
    assert result.exit_code == 1
    assert "metadata.yaml" in result.output
    assert "Traceback" not in result.output


def test_progress_only_on_a_terminal_and_only_after_the_delay() -> None:
    piped = io.StringIO()
    with Progress(10, "read", stream=piped, delay_s=0.0) as bar:
        for _ in range(10):
            bar.advance()
    assert piped.getvalue() == ""
    quick = Terminal()
    with Progress(10, "read", stream=quick, delay_s=60.0) as bar:
        bar.advance()
    assert quick.getvalue() == ""
    slow = Terminal()
    with Progress(4, "read", stream=slow, delay_s=0.0) as bar:
        bar.advance()
    assert "read [" in slow.getvalue()
    assert slow.getvalue().rstrip().endswith("s")
    assert "100%" in slow.getvalue()  # completed on exit


def _many_gaps(n: int = 2000) -> GyroStream:
    """Seven 0.1 s gaps early on, then one 1.0 s gap near the end (5 ms sampling)."""
    t = 10**18 + np.arange(n, dtype=np.int64) * 5_000_000
    for k in range(7):
        t[100 * (k + 1) :] += 100_000_000
    t[1800:] += 1_000_000_000
    omega = np.zeros((n, 3))
    omega[:, 0] = 0.1
    return GyroStream(t_ns=t, omega_b=omega, source="t", format="sim", frame_id="imu", alt_t_ns=t + 1000)


def test_table_lists_the_largest_events_of_each_kind(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "log.bag", _many_gaps())
    result = CliRunner().invoke(cli, ["info", str(path)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    head = next(i for i, line in enumerate(lines) if line.strip().startswith("gap: 8 event(s)"))
    listed = lines[head + 1 : head + 4]
    # Largest first: the 1.0 s gap (before sample 1800), then two of the 0.1 s ones.
    assert "no sample for 1.005 s before sample 1800" in listed[0]
    assert all("no sample for 0.105 s" in line for line in listed[1:])
    assert lines[head + 4].strip() == "… and 5 more"
    # Times relative to the first sample: the big gap starts 1799 × 5 ms + 7 × 0.1 s in.
    assert listed[0].strip().startswith("+9.695 s:")


def test_gap_factor_is_the_same_option_as_for_integrate(tmp_path: Path) -> None:
    t = 10**18 + np.arange(400, dtype=np.int64) * 5_000_000
    t[200:] += 15_000_000  # one 20 ms interval: 4 × the median
    stream = GyroStream(t_ns=t, omega_b=np.zeros((400, 3)), source="t", format="sim", alt_t_ns=t)
    path = write_bag(tmp_path / "log.bag", stream)
    default = json.loads(CliRunner().invoke(cli, ["info", str(path), "--json", "-"]).output)
    assert default["stream"]["gaps"] == 0
    assert default["streams"][0]["gap_factor"] == 5.0
    result = CliRunner().invoke(cli, ["info", str(path), "--gap-factor", "3", "--json", "-"])
    assert result.exit_code == 0, result.output
    tight = json.loads(result.output)
    assert tight["stream"]["gaps"] == 1
    assert tight["streams"][0]["gap_factor"] == 3.0
    gap = next(e for e in tight["streams"][0]["events"] if e["kind"] == "gap")
    assert (gap["t0_ns"], gap["t1_ns"]) == (int(t[199]), int(t[200]))
    bad = CliRunner().invoke(cli, ["info", str(path), "--gap-factor", "0.5"])
    assert bad.exit_code == 1
    assert "--gap-factor" in bad.output


def test_topic_rate_is_the_stream_blocks_median_rate(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "log.mcap", _gappy())
    info = build_info(path)
    (topic,) = info["topics"]
    n, t = info["stream"]["samples"], _gappy().alt_t_ns
    assert t is not None
    # One definition, 1 / median interval: the gap makes the mean over the span differ.
    assert topic["rate_hz"] == info["stream"]["rate_hz"] == pytest.approx(1e9 / float(np.median(np.diff(t))))
    assert topic["rate_from"] == "median_interval"
    assert (n - 1) * 1e9 / (t[-1] - t[0]) < 0.9 * topic["rate_hz"]
    assert topic["type"] == "sensor_msgs/msg/Imu"  # an MCAP file in the ROS 2 profile: ROS 2 spelling
    text = render(info)
    assert f"{topic['rate_hz']:.3f} Hz" in text.splitlines()[2]
    assert text.count(f"{topic['rate_hz']:.3f} Hz") == 2  # the topic table and the stream block agree
    assert "1 / median interval" in text


def test_realdata_rates_agree_and_ros1_types_are_spelled_as_ros1(realdata: Path) -> None:
    info = build_info(realdata / "ros1-imu_tools" / "phidgets_imu_upside_down.bag")
    topics = {t["name"]: t for t in info["topics"]}
    assert {n: t["type"] for n, t in topics.items()} == {
        "/imu/data_raw": "sensor_msgs/Imu",
        "/imu/mag": "sensor_msgs/MagneticField",
    }
    imu = topics["/imu/data_raw"]
    assert imu["rate_hz"] == info["stream"]["rate_hz"] == pytest.approx(250.0, rel=1e-3)  # README: 250 Hz
    assert topics["/imu/mag"]["rate_from"] == "listing_mean"
    lines = render(info).splitlines()
    assert any(line.split()[:2] == ["/imu/data_raw", "sensor_msgs/Imu"] and "250.007 Hz" in line for line in lines)
    assert "  rate         250.007 Hz" in "\n".join(lines)
    assert any("~248.277 Hz" in line for line in lines if "/imu/mag" in line)
    ros2 = build_info(realdata / "ros2-imu_tools" / "phidgets_imu_upside_down_mcap")
    assert ros2["topics"][0]["type"] == "sensor_msgs/msg/Imu"


@pytest.mark.parametrize("listed", [300, 900])
def test_stale_metadata_count_is_flagged_and_the_count_read_shown(tmp_path: Path, listed: int) -> None:
    n, dt_ns = 601, 5_000_000
    t = np.arange(n, dtype=np.int64) * dt_ns
    stream = GyroStream(t_ns=t, omega_b=np.ones((n, 3)), source="test", format="sim", alt_t_ns=t + 1000)
    folder = write_bag(tmp_path / "bag", stream)
    meta = folder / "metadata.yaml"
    text = meta.read_text()
    assert text.count(f"message_count: {n}") >= 1
    meta.write_text(text.replace(f"message_count: {n}", f"message_count: {listed}"))
    info = build_info(folder)
    (topic,) = info["topics"]
    kinds = [e["kind"] for e in info["streams"][0]["events"]]
    if listed < n:
        assert topic["count"] == n  # what the file holds, not the stale listing
        assert topic["rate_hz"] == pytest.approx(1e9 / dt_ns)
        assert "listing" in kinds
    else:
        assert topic["count"] == listed  # the listing stands; the shortfall is an event
        assert "truncated" in kinds
        assert "listing" not in kinds


def test_omega_range_includes_a_wild_spike(tmp_path: Path) -> None:
    path = tmp_path / "spike.csv"
    rows = ["t_ns,gx_rad_s,gy_rad_s,gz_rad_s"] + [f"{i * 5_000_000},0.1,0.2,0.2" for i in range(50)]
    rows[20] = "95000000,1e200,0,0"
    path.write_text("\n".join(rows) + "\n")
    result = CliRunner().invoke(cli, ["info", str(path), "--json", "-"])
    assert result.exit_code == 0, result.output
    entry = json.loads(result.stdout)["streams"][0]
    assert entry["omega_abs_rad_s"]["max"] == 1e200
    assert entry["omega_abs_rad_s"]["min"] == pytest.approx(0.3)
