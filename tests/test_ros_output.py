"""Results as ROS 2 messages (``-o out.mcap``, ``-o out_bag/``), read back by mcap's and rosbags' own readers."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from numpy.typing import NDArray

from imuprop import simulate as sim
from imuprop.cli import cli
from imuprop.simulate.bag import FillerTopic, ImuTopic, write_bag

T0_NS = 1_700_000_000_123_456_789
ROOT = Path(__file__).resolve().parents[1]


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def make_log(path: Path, **options: Any) -> Path:
    """A jittered coning log with its truth as ``Imu.orientation`` and an image topic beside it."""
    m = sim.motion("coning", rate_hz=200.0, duration_s=2.0, jitter=0.2, seed=3, t0_ns=T0_NS)
    stream = sim.to_stream(m, source=str(path))
    filler = FillerTopic(payload_bytes=300, every=25)
    return write_bag(path, [ImuTopic("/imu/data", stream, stream.reference)], filler=filler, **options)


@pytest.fixture(params=["mcap", "bag", "ros2"])
def log(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    name = {"mcap": "in.mcap", "bag": "in.bag", "ros2": "in_bag"}[request.param]
    return make_log(tmp_path / name)


def csv_columns(path: Path) -> dict[str, NDArray[Any]]:
    names = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=str)
    out: dict[str, NDArray[Any]] = {n: data[:, k].astype(np.float64) for k, n in enumerate(names)}
    out["t_ns"] = data[:, 0].astype(np.int64)
    return out


def mcap_messages(path: Path) -> dict[str, list[tuple[int, Any, Any]]]:
    """Per topic: (log time, decoded message or None, raw message record), with mcap's ROS 2 decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, Any, Any]]] = {}
    decoders: dict[int, Any] = {}
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            decoded = None
            if channel.message_encoding == "cdr":
                assert schema is not None
                assert schema.encoding == "ros2msg"
                if schema.id not in decoders:
                    decoders[schema.id] = DecoderFactory().decoder_for("cdr", schema)
                decoded = decoders[schema.id](message.data)
            out.setdefault(channel.topic, []).append((message.log_time, decoded, message))
    return out


def bag_messages(path: Path) -> dict[str, list[tuple[int, Any, bytes]]]:
    """Per topic: (record time, deserialised message, raw CDR), with rosbags' reader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list[tuple[int, Any, bytes]]] = {}
    store = get_typestore(Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype), bytes(raw)))
    return out


def input_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    if path.suffix == ".mcap":
        return {k: [(t, m.data) for t, _, m in v] for k, v in mcap_messages(path).items()}
    return {k: [(t, raw) for t, _, raw in v] for k, v in bag_messages(path).items()}


def stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def quat_wxyz(msg: Any) -> list[float]:
    q = msg.quaternion
    return [q.w, q.x, q.y, q.z]


def integrate(log: Path, out: Path, tmp_path: Path, *extra: str) -> dict[str, NDArray[Any]]:
    csv = tmp_path / "out.csv"
    code, _, err = invoke("integrate", str(log), "-o", str(out), "-o", str(csv), *extra)
    assert code == 0, err
    return csv_columns(csv)


def check_orientation(messages: list[tuple[int, Any, Any]], cols: dict[str, NDArray[Any]]) -> None:
    stamps = np.array([stamp_ns(m.header) for _, m, _ in messages], np.int64)
    assert np.array_equal(stamps, cols["t_ns"])
    assert np.array_equal(np.array([t for t, _, _ in messages], np.int64), cols["t_ns"])
    q = np.array([quat_wxyz(m) for _, m, _ in messages])
    expected = np.column_stack([cols[c] for c in ("qw", "qx", "qy", "qz")])
    assert np.max(np.abs(q - expected)) <= 1e-12
    assert {m.header.frame_id for _, m, _ in messages} == {"world"}


def test_mcap_output_read_back_with_the_mcap_ros2_decoder(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.mcap"
    cols = integrate(log, out, tmp_path, "--with-input")
    got = mcap_messages(out)
    check_orientation(got["/imuprop/quat_exp_cubic/orientation"], cols)
    drift = got["/imuprop/quat_exp_cubic/drift_deg"]
    assert np.array_equal([t for t, _, _ in drift], cols["t_ns"])
    assert np.max(np.abs(np.array([m.data for _, m, _ in drift]) - cols["error_deg"])) <= 1e-12
    reference = got["/imuprop/reference/orientation"]
    assert np.array_equal([stamp_ns(m.header) for _, m, _ in reference], cols["t_ns"])
    imu = mcap_messages(log)["/imu/data"] if log.suffix == ".mcap" else bag_messages(log)["/imu/data"]
    truth = {stamp_ns(m.header): m.orientation for _, m, _ in imu}  # the log's own Imu.orientation
    for _, msg, _ in reference:
        q = truth[stamp_ns(msg.header)]
        assert quat_wxyz(msg) == pytest.approx([q.w, q.x, q.y, q.z], abs=1e-12)
    recorded = input_messages(log)
    for topic, messages in recorded.items():  # every input message, as recorded
        assert Counter((t, m.data) for t, _, m in got[topic]) == Counter(messages)
    assert {"/imu/data", "/camera/image_raw"} <= set(recorded)


def test_ros2_bag_output_read_back_with_rosbags(log: Path, tmp_path: Path) -> None:
    out = tmp_path / "out_bag"
    cols = integrate(log, out, tmp_path, "--with-input")
    got = bag_messages(out)
    check_orientation(got["/imuprop/quat_exp_cubic/orientation"], cols)
    drift = got["/imuprop/quat_exp_cubic/drift_deg"]
    assert np.max(np.abs(np.array([m.data for _, m, _ in drift]) - cols["error_deg"])) <= 1e-12
    recorded = bag_messages(log) if log.suffix != ".mcap" else None
    source = input_messages(log)
    for topic, messages in source.items():
        assert [t for t, _, _ in got[topic]] == [t for t, _ in messages]
    if recorded is not None:  # ROS 1 messages become ROS 2 ones: the same fields but Header.seq
        for (_, a, _), (_, b, _) in zip(got["/imu/data"], recorded["/imu/data"], strict=True):
            assert stamp_ns(a.header) == stamp_ns(b.header)
            assert (a.angular_velocity.x, a.angular_velocity.z) == (b.angular_velocity.x, b.angular_velocity.z)
    else:
        assert [raw for _, _, raw in got["/imu/data"]] == [m for _, m in source["/imu/data"]]


def test_bag_rows_and_metadata_are_those_of_rosbags_write_a_message_at_a_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sqlite3

    from imuprop.writers import ros

    log = make_log(tmp_path / "in.bag")  # ROS 1 input: its messages are migrated on the way
    monkeypatch.setattr(ros, "BATCH_MESSAGES", 300)  # several batches
    bags = []
    for name, insert in (("bulk", ros.insert), ("one_by_one", None)):
        if insert is None:
            monkeypatch.setattr(
                ros,
                "insert",
                lambda w, conns, batch, payloads: [
                    w.write(conns[k], t, d)
                    for t, k, d in zip(batch.t_ns.tolist(), batch.topic.tolist(), payloads, strict=True)
                ],
            )
        (tmp_path / name).mkdir()
        integrate(log, tmp_path / name / "out_bag", tmp_path, "--with-input")
        bags.append(tmp_path / name / "out_bag")
    rows = []
    for bag in bags:
        (db,) = bag.glob("*.db3")
        with sqlite3.connect(db) as con:
            rows.append(con.execute("SELECT topic_id, timestamp, data FROM messages ORDER BY id").fetchall())
    assert len(rows[0]) > 1000
    assert rows[0] == rows[1]
    assert (bags[0] / "metadata.yaml").read_text() == (bags[1] / "metadata.yaml").read_text()


def test_without_input_only_the_results_are_written(tmp_path: Path) -> None:
    log = make_log(tmp_path / "in.mcap")
    out = tmp_path / "out.mcap"
    integrate(log, out, tmp_path)
    assert set(mcap_messages(out)) == {
        "/imuprop/quat_exp_cubic/orientation",
        "/imuprop/quat_exp_cubic/drift_deg",
        "/imuprop/reference/orientation",
        "/imuprop/events",  # the jitter event
    }


def test_events_are_json_strings_at_their_start(tmp_path: Path) -> None:
    out, report = tmp_path / "gimbal.mcap", tmp_path / "gimbal.json"
    code, _, err = invoke(
        "integrate", str(ROOT / "sample_data" / "gimbal_pass.csv"), "-o", str(out), "--report", str(report)
    )
    assert code == 0, err
    events = json.loads(report.read_text())["events"]
    assert events
    got = mcap_messages(out)["/imuprop/events"]
    assert [json.loads(m.data) for _, m, _ in got] == events
    assert [t for t, _, _ in got] == [e["t0_ns"] for e in events]


def test_with_input_is_refused_for_a_table_or_outputs_that_cannot_hold_it(tmp_path: Path) -> None:
    csv_log = ROOT / "sample_data" / "coning.csv"
    code, _, err = invoke("integrate", str(csv_log), "-o", str(tmp_path / "o.mcap"), "--with-input")
    assert code == 1
    assert err.startswith("Error: --with-input:")
    assert "csv log, not a bag or MCAP file" in err
    log = make_log(tmp_path / "in.mcap")
    code, _, err = invoke("integrate", str(log), "-o", str(tmp_path / "o.csv"), "--with-input")
    assert code == 1
    assert ".mcap outputs and ROS 2 bag folders" in err
    assert not (tmp_path / "o.csv").exists()


def test_an_existing_folder_is_not_overwritten(tmp_path: Path) -> None:
    log = make_log(tmp_path / "in.mcap")
    (tmp_path / "taken").mkdir()
    code, _, err = invoke("integrate", str(log), "-o", str(tmp_path / "taken"))
    assert code == 1
    assert "taken" in err


@pytest.mark.parametrize("out_name", ["out.mcap", "out_bag"])
def test_an_input_message_logged_past_int64_is_refused_and_nothing_is_written(tmp_path: Path, out_name: str) -> None:
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    log = make_log(tmp_path / "in.mcap")
    late = tmp_path / "late.mcap"
    with log.open("rb") as fh, late.open("wb") as out:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="test")
        schemas = {k: writer.register_schema(s.name, s.encoding, s.data) for k, s in summary.schemas.items()}
        channels = {k: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id])
                    for k, c in summary.channels.items()}  # fmt: skip
        for _, channel, message in reader.iter_messages():
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        camera = next(k for k, c in summary.channels.items() if c.topic == "/camera/image_raw")
        writer.add_message(channels[camera], 2**64 - 5, b"\x00\x01\x00\x00", 2**64 - 5)  # MCAP allows it
        writer.finish()  # type: ignore[no-untyped-call]
    target = tmp_path / out_name
    code, _, err = invoke("integrate", str(late), "-o", str(target), "--with-input")
    assert code == 1
    assert err.strip().splitlines()[-1] == (
        f"Error: {target}: cannot write ROS messages: a message is logged at {2**64 - 5} ns,"
        " past the 2^63 - 1 ns imuprop's stamps hold"
    )
    assert not target.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mcap", "late.mcap"]


def test_the_record_loops_compile_is_announced_on_the_bars_terminal_only(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import io

    import imuprop.kernels
    from imuprop.pipeline import run
    from imuprop.progress import Progress
    from imuprop.writers import ros

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    m = sim.motion("coning", rate_hz=100.0, duration_s=1.0)
    result = run(sim.to_stream(m, source=str(tmp_path / "x.csv")))
    cached = {"now": False}
    monkeypatch.setattr(imuprop.kernels, "is_cached", lambda kernel: cached["now"])
    shown = []
    for enabled, is_cached in ((True, False), (False, False), (True, True)):
        cached["now"] = is_cached
        terminal = Terminal()
        ros.write(tmp_path / "out.mcap", result, Progress(1, "writing", enabled=enabled, stream=terminal))
        shown.append(terminal.getvalue())
    assert shown[0].startswith("compiling the MCAP record writer once; cached in ")
    assert shown[1:] == ["", ""]  # --quiet (or not a terminal), and a cache that holds it
