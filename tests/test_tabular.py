"""CSV reader: layouts and units from the header, exact time, clear errors."""

from __future__ import annotations

import csv
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

import imuprop
from imuprop.errors import InputError, UnitsError
from imuprop.readers import tabular
from imuprop.readers.stamps import parse_time_ns
from imuprop.readers.tabular import split_unit


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --- real recordings ----------------------------------------------------------------


@pytest.mark.realdata
def test_xio_reads_deg_s_converted_with_uneven_spacing(realdata: Path) -> None:
    path = realdata / "x-io-fusion" / "sensor_data.csv"
    stream = imuprop.read(path)
    with path.open() as fh:
        rows = list(csv.reader(fh))[1:]
    assert len(stream) == len(rows) == 13514
    expected_t = np.array([int(Decimal(r[0]) * 10**9) for r in rows], dtype=np.int64)
    np.testing.assert_array_equal(stream.t_ns, expected_t)
    raw = np.array([[float(v) for v in r[1:4]] for r in rows])
    np.testing.assert_allclose(stream.omega_b, np.radians(raw), rtol=0, atol=1e-15)
    dt = np.diff(stream.t_ns)
    assert dt.min() < 8_000_000  # 7.6 ms ... 30 ms as documented
    assert dt.max() > 29_000_000
    assert stream.meta["gyro_unit"] == "deg/s"
    # accelerometer in g converted to m/s²: |a| at rest ≈ 9.8
    assert 9.5 < float(np.median(np.linalg.norm(stream.accel, axis=1))) < 10.1  # type: ignore[arg-type]


@pytest.mark.realdata
def test_euroc_reads_exact_integer_timestamps(realdata: Path) -> None:
    path = realdata / "euroc-v1_02" / "imu_excerpt" / "mav0" / "imu0" / "data.csv"
    stream = imuprop.read(path)
    lines = path.read_text().splitlines()[1:]
    expected = np.array([int(ln.split(",")[0]) for ln in lines], dtype=np.int64)
    assert len(stream) == 7999
    np.testing.assert_array_equal(stream.t_ns, expected)
    assert stream.t_ns.dtype == np.int64
    first = [float(v) for v in lines[0].split(",")[1:4]]
    np.testing.assert_array_equal(stream.omega_b[0], first)
    assert stream.meta["time_unit"] == "ns"
    assert stream.reference is None


@pytest.mark.realdata
def test_euroc_ground_truth_quaternion_columns_recognised(realdata: Path) -> None:
    header = tabular.read_header(realdata / "euroc-v1_02" / "groundtruth" / "V102_groundtruth.csv")
    cols = tabular.quaternion_columns(header)
    assert cols is not None
    assert [c.name for c in cols] == ["q_RS_w []", "q_RS_x []", "q_RS_y []", "q_RS_z []"]


# --- header recognition --------------------------------------------------------------


@pytest.mark.parametrize(
    ("cell", "base", "unit"),
    [
        ("#timestamp [ns]", "timestamp", "ns"),
        ("w_RS_S_x [rad s^-1]", "w_rs_s_x", "rad s^-1"),
        ("Gyroscope X (deg/s)", "gyroscope x", "deg/s"),
        ("t_ns", "t", "ns"),
        ("wx_rad_s", "wx", "rad/s"),
        ("gyro_x_dps", "gyro_x", "deg/s"),
        ("gx", "gx", None),
    ],
)
def test_split_unit(cell: str, base: str, unit: str | None) -> None:
    assert split_unit(cell) == (base, unit)


@pytest.mark.parametrize(
    ("text", "delimiter"),
    [
        ("time_ms,gx_dps,gy_dps,gz_dps\n0,1,2,3\n10,4,5,6\n", ","),
        ("time_ms;gx_dps;gy_dps;gz_dps\n0;1;2;3\n10;4;5;6\n", ";"),
        ("time_ms\tgx_dps\tgy_dps\tgz_dps\n0\t1\t2\t3\n10\t4\t5\t6\n", "\t"),
        ("time_ms gx_dps  gy_dps gz_dps\n0 1 2 3\n10   4 5 6\n", "whitespace"),
    ],
)
def test_delimiters_detected(tmp_path: Path, text: str, delimiter: str) -> None:
    stream = imuprop.read(write(tmp_path / "log.csv", text))
    np.testing.assert_array_equal(stream.t_ns, [0, 10_000_000])
    np.testing.assert_allclose(stream.omega_b, np.radians([[1, 2, 3], [4, 5, 6]]), rtol=1e-15)
    assert stream.meta["delimiter"] == delimiter


def test_rostopic_echo_layout(tmp_path: Path) -> None:
    text = (
        "%time,field.header.seq,field.header.stamp,field.header.frame_id,"
        "field.angular_velocity.x,field.angular_velocity.y,field.angular_velocity.z\n"
        "1500000000123456789,0,1500000000100000001,imu,0.1,0.2,0.3\n"
        "1500000000133456789,1,1500000000110000002,imu,0.4,0.5,0.6\n"
    )
    stream = imuprop.read(
        write(tmp_path / "echo.csv", text), time_col="field.header.stamp", time_unit="ns", gyro_unit="rad/s"
    )
    np.testing.assert_array_equal(stream.t_ns, [1500000000100000001, 1500000000110000002])
    np.testing.assert_array_equal(stream.omega_b, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])


def test_units_missing_asks_for_options(tmp_path: Path) -> None:
    path = write(tmp_path / "plain.csv", "t,gx,gy,gz\n0.0,1,2,3\n0.01,1,2,3\n")
    with pytest.raises(UnitsError, match="time_unit="):
        imuprop.read(path)
    with pytest.raises(UnitsError, match="gyro_unit="):
        imuprop.read(path, time_unit="s")
    stream = imuprop.read(path, time_unit="s", gyro_unit="deg/s")
    np.testing.assert_array_equal(stream.t_ns, [0, 10_000_000])
    np.testing.assert_allclose(stream.omega_b[0], np.radians([1, 2, 3]))
    assert stream.meta["gyro_unit_from"] == "option"


def test_option_contradicting_header_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path / "log.csv", "t_s,gx_dps,gy_dps,gz_dps\n0,1,2,3\n1,1,2,3\n")
    with pytest.raises(UnitsError, match="contradicts"):
        imuprop.read(path, gyro_unit="rad/s")


def test_headerless_with_explicit_columns(tmp_path: Path) -> None:
    path = write(tmp_path / "raw.txt", "5 0.1 0.2 0.3 9\n6 0.4 0.5 0.6 9\n")
    stream = imuprop.read(path, time_col="0", gyro_cols=("1", "2", "3"), time_unit="ms", gyro_unit="rad/s")
    np.testing.assert_array_equal(stream.t_ns, [5_000_000, 6_000_000])
    np.testing.assert_array_equal(stream.omega_b[1], [0.4, 0.5, 0.6])


def test_quaternion_columns_any_order_become_reference(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    lines = ["t_ns,gx_rad_s,gy_rad_s,gz_rad_s,qx,qy,qz,qw"]
    for i in range(5):
        lines.append(f"{i * 1000},0,0,0,{float(q[i, 1])!r},{float(q[i, 2])!r},{float(q[i, 3])!r},{float(q[i, 0])!r}")
    lines[3] = "2000,0,0,0,nan,nan,nan,nan"
    stream = imuprop.read(write(tmp_path / "q.csv", "\n".join(lines) + "\n"))
    ref = stream.reference
    assert ref is not None
    np.testing.assert_array_equal(ref.t_ns, [0, 1000, 3000, 4000])
    np.testing.assert_allclose(ref.quat_wxyz, q[[0, 1, 3, 4]], rtol=0, atol=1e-15)
    assert ref.skipped_nonfinite == 1


# --- exact time -------------------------------------------------------------------------


def test_time_parsing_is_exact() -> None:
    values = np.array(["1403715523.912140001", "0.000000001", "-1.5", "2", ".25", "1.4e-3", "0.0000000015"])
    got = parse_time_ns(values, "s", Path("x.csv"), "t")
    assert got.tolist() == [1403715523912140001, 1, -1500000000, 2000000000, 250000000, 1400000, 2]
    assert parse_time_ns(np.array(["1.5", "12"]), "us", Path("x.csv"), "t").tolist() == [1500, 12000]
    big = parse_time_ns(np.array(["1403715523912140123"]), "ns", Path("x.csv"), "t")
    assert int(big[0]) == 1403715523912140123  # 2**60 range: float64 would round this


# --- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"\n\n", "empty file"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n", "no data rows|found none"),
        (b"alpha,beta,gamma\n1,2,3\n", "no time column recognised.*columns: alpha, beta, gamma"),
        (b"t_ns,a,b,c\n1,2,3,4\n", "no gyro columns recognised.*columns: t_ns, a, b, c"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n1,0.1,0.2,0.3\n2,0.1,oops,0.3\n", "gy_rad_s.*'oops'.*row 2"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n1,0.1,0.2,0.3\nabc,0.1,0.2,0.3\n", "time column 't_ns'.*'abc'"),
        (b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n1,0.1,0.2,0.3\n2,0.1\n3,0.1,0.2,0.3\n", "line 3: expected 4 fields"),
        (b"t_s,gx_rad_s,gy_rad_s,gz_rad_s\n1,0.1,0.2,0.3\n1e30,0.1,0.2,0.3\n", "outside the int64 ns range"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00", "binary"),
    ],
)
def test_bad_input_is_a_one_line_input_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    with pytest.raises(InputError, match=message) as info:
        imuprop.read(path)
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)


def test_spreadsheet_quirks_bom_quotes_and_comments(tmp_path: Path) -> None:
    text = (
        "# exported 2026-12-01 by a logger\n"
        "# units in the header\n"
        '"t_ns","gx_rad_s","gy_rad_s","gz_rad_s"\n'
        "0,0.1,0.2,0.3\n"
        "# sensor re-armed here\n"
        "5,0.4,0.5,0.6\n"
    )
    path = tmp_path / "excel.csv"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode())
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, [0, 5])
    np.testing.assert_array_equal(stream.omega_b, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    assert stream.meta["columns"] == ["t_ns", "gx_rad_s", "gy_rad_s", "gz_rad_s"]


def test_comment_lines_in_a_whitespace_table(tmp_path: Path) -> None:
    path = write(tmp_path / "log.txt", "# a comment\ntime_ms gx_dps gy_dps gz_dps\n0 1 2 3\n# gap\n10 4 5 6\n")
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, [0, 10_000_000])


@pytest.mark.parametrize(
    "head",
    [
        "# t_ns gx_rad_s gy_rad_s gz_rad_s",
        "# an IMU log\n#   t_ns  gx_rad_s gy_rad_s  gz_rad_s",
        "#t_ns gx_rad_s gy_rad_s gz_rad_s",
    ],
    ids=["hash-space", "after-a-comment", "hash-glued"],
)
def test_a_whitespace_header_behind_a_hash_names_the_columns(tmp_path: Path, head: str) -> None:
    # TUM-style "# t wx wy wz": the lone "#" is a cell of its own when split at blanks, not a column.
    path = write(tmp_path / "log.txt", head + "\n0 1 2 3\n10 4 5 6\n")
    stream = imuprop.read(path)
    assert stream.meta["columns"][1:] == ["gx_rad_s", "gy_rad_s", "gz_rad_s"]
    assert stream.meta["time_column"].lstrip("#") == "t_ns"
    np.testing.assert_array_equal(stream.t_ns, [0, 10])
    np.testing.assert_array_equal(stream.omega_b, [[1, 2, 3], [4, 5, 6]])


def test_cut_short_last_line_is_dropped_with_an_event(tmp_path: Path) -> None:
    path = write(tmp_path / "cut.csv", "t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,0.1,0.2,0.3\n5,0.4,0.5,0.6\n10,0.7")
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, [0, 5])
    (event,) = stream.events
    assert event.kind == "truncated"
    assert event.data["line"] == 4


def test_a_short_row_inside_the_table_is_refused_with_its_line(tmp_path: Path) -> None:
    path = write(tmp_path / "bad.csv", "t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,0.1,0.2,0.3\n5,0.4\n10,0.7,0.8,0.9\n")
    with pytest.raises(InputError, match=r"line 3: expected 4 fields as in the header, found 2"):
        imuprop.read(path)


@pytest.mark.parametrize(
    ("header", "message"),
    [
        ("t_ns,gx_rad_s,gy_rad_s,gz_rad_s,wx_rad_s,wy_rad_s,wz_rad_s", "several column sets.*gyro_cols="),
        ("t_ns,timestamp_ns,gx_rad_s,gy_rad_s,gz_rad_s", "several columns could be the time.*time_col="),
    ],
)
def test_ambiguous_columns_are_refused_not_guessed(tmp_path: Path, header: str, message: str) -> None:
    width = header.count(",") + 1
    path = write(tmp_path / "amb.csv", header + "\n" + ",".join(["1"] * width) + "\n" + ",".join(["2"] * width) + "\n")
    with pytest.raises(InputError, match=message):
        imuprop.read(path)


def test_same_gyro_column_three_times_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path / "log.csv", "t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,1,2,3\n1,1,2,3\n")
    with pytest.raises(InputError, match="three different columns"):
        imuprop.read(path, gyro_cols=("1", "1", "1"))


@pytest.mark.parametrize("delimiter", ["", ",,", "ab"])
def test_bad_delimiter_option(tmp_path: Path, delimiter: str) -> None:
    from imuprop.errors import ConfigError

    path = write(tmp_path / "log.csv", "t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,1,2,3\n1,1,2,3\n")
    with pytest.raises(ConfigError, match="delimiter"):
        imuprop.read(path, delimiter=delimiter)


def test_named_delimiters(tmp_path: Path) -> None:
    path = write(tmp_path / "log.tsv", "t_ns\tgx_rad_s\tgy_rad_s\tgz_rad_s\n0\t1\t2\t3\n1\t1\t2\t3\n")
    assert len(imuprop.read(path, delimiter="tab")) == 2
    assert len(imuprop.read(path, delimiter="\\t")) == 2
