"""Table layouts met in the field: PX4's ulog2csv export, compressed logs, RepoIMU, folders, missing units."""

from __future__ import annotations

import bz2
import gzip
import json
import lzma
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import zstandard
from click.testing import CliRunner
from test_readers_ulog import OMEGA, attitude, gyro_log

import imuprop
from imuprop.cli import cli
from imuprop.errors import InputError, UnitsError
from imuprop.readers import find_reader
from imuprop.reference import read_reference_file

SAMPLE_DATA = Path(__file__).resolve().parents[1] / "sample_data"


def run_cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.output


def ulog2csv(log: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[Path, Path]:
    """pyulog's own CSV export of ``log``'s sensor_combined and vehicle_attitude, into ``out``."""
    from pyulog.ulog2csv import convert_ulog2csv

    convert_ulog2csv(str(log), "sensor_combined,vehicle_attitude", str(out), ",", None, None)
    capsys.readouterr()  # it prints the files it writes
    return out / f"{log.stem}_sensor_combined_0.csv", out / f"{log.stem}_vehicle_attitude_0.csv"


# --- PX4's ulog2csv export ---------------------------------------------------------------


@pytest.mark.realdata
def test_ulog2csv_of_the_sample_reads_as_the_ulog_does(
    realdata: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = realdata / "px4-ulog" / "sample.ulg"
    gyro, att = ulog2csv(log, tmp_path, capsys)
    direct = imuprop.read(log)
    table = imuprop.read(gyro)
    assert table.meta["time_unit"] == "us"
    assert table.meta["gyro_columns"] == ["gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"]
    assert table.meta["gyro_unit"] == "rad/s"
    np.testing.assert_array_equal(table.t_ns, direct.t_ns)
    # The export prints each float32 by its shortest text: read back, it is the same float32.
    np.testing.assert_array_equal(table.omega_b.astype(np.float32), direct.omega_b.astype(np.float32))
    assert direct.accel is not None
    assert table.accel is not None
    np.testing.assert_array_equal(table.accel.astype(np.float32), direct.accel.astype(np.float32))
    ref = read_reference_file(att)
    assert direct.reference is not None
    np.testing.assert_array_equal(ref.t_ns, direct.reference.t_ns)
    np.testing.assert_allclose(ref.quat_wxyz, direct.reference.quat_wxyz, rtol=0, atol=1e-7)
    for name, args in (("ulog", (str(log),)), ("csv", (str(gyro), "--reference", str(att)))):
        code, out = run_cli("compare", *args, "--bias", "fit", "--report", str(tmp_path / f"{name}.json"))
        assert code == 0, out
    finals = [
        json.loads((tmp_path / f"{n}.json").read_text())["runs"][0]["drift"]["final_deg"] for n in ("ulog", "csv")
    ]
    assert finals[1] == pytest.approx(finals[0], abs=1e-4)


def test_ulog2csv_of_a_built_log_needs_only_the_reference(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gyro, att = ulog2csv(gyro_log(tmp_path / "built.ulg", 500), tmp_path, capsys)
    code, out = run_cli("compare", str(gyro), "--reference", str(att), "--report", str(tmp_path / "r.json"))
    assert code == 0, out
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["runs"][0]["drift"]["max_deg"] < 1e-3


def test_indexed_columns_are_components_not_units(tmp_path: Path) -> None:
    times = np.arange(50, dtype=np.float64) * 4e-3
    quats = attitude(times)
    rows = [
        f"{2_000_000 + 4000 * i},{OMEGA[0]},{OMEGA[1]},{OMEGA[2]},{','.join(map(repr, quats[i].tolist()))}"
        for i in range(50)
    ]
    path = tmp_path / "px4.csv"
    path.write_text("timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2],q[0],q[1],q[2],q[3]\n" + "\n".join(rows) + "\n")
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.t_ns, (2_000_000 + 4000 * np.arange(50)) * 1000)
    np.testing.assert_array_equal(stream.omega_b[0], OMEGA)
    assert stream.reference is not None
    np.testing.assert_allclose(stream.reference.quat_wxyz, quats, rtol=0, atol=1e-15)
    named = imuprop.read(path, gyro_cols=("gyro_rad[0]", "gyro_rad[1]", "gyro_rad[2]"))
    np.testing.assert_array_equal(named.omega_b, stream.omega_b)
    # Indices without a unit-bearing name: still components, and the unit is asked for.
    bare = tmp_path / "bare.csv"
    bare.write_text("timestamp,w[0],w[1],w[2]\n0,1,2,3\n4000,1,2,3\n")
    with pytest.raises(UnitsError, match=r"gyro columns w\[0\], w\[1\], w\[2\] state no unit; pass gyro_unit="):
        imuprop.read(bare)
    assert imuprop.read(bare, gyro_unit="deg/s").meta["time_unit"] == "us"
    # A decimal timestamp is not PX4's integer µs: asked for, not read as µs.
    seconds = tmp_path / "seconds.csv"
    seconds.write_text("timestamp,gyro_rad[0],gyro_rad[1],gyro_rad[2]\n0.000,1,2,3\n0.004,1,2,3\n")
    with pytest.raises(UnitsError, match=r"expected the integer µs of PX4's export.*found '0.000' in data row 1"):
        imuprop.read(seconds)
    np.testing.assert_array_equal(imuprop.read(seconds, time_unit="s").t_ns, [0, 4_000_000])


# --- compressed logs ----------------------------------------------------------------


COMPRESSORS: dict[str, Callable[[bytes], bytes]] = {
    ".gz": gzip.compress,
    ".bz2": bz2.compress,
    ".xz": lzma.compress,
    ".zst": lambda raw: zstandard.ZstdCompressor().compress(raw),
}


def _report(tmp_path: Path, log: Path, ref: Path, name: str) -> dict[str, object]:
    out = tmp_path / f"{name}.json"
    code, text = run_cli("compare", str(log), "--reference", str(ref), "--report", str(out))
    assert code == 0, text
    report = json.loads(out.read_text())
    report["input"].pop("path")
    report["reference"].pop("source")
    for run in report["runs"]:
        run.pop("samples_per_s")  # a speed, measured
    report.pop("timings_s")  # times, measured
    return report  # type: ignore[no-any-return]


@pytest.mark.parametrize("suffix", list(COMPRESSORS))
def test_every_compression_gives_the_same_stream_and_report(tmp_path: Path, suffix: str) -> None:
    plain = SAMPLE_DATA / "coning.csv"
    tum = tmp_path / "ref.tum"
    truth = imuprop.read(plain).reference
    assert truth is not None
    tum.write_text(
        "".join(f"{t // 10**9}.{t % 10**9:09d} 0 0 0 {q[1]!r} {q[2]!r} {q[3]!r} {q[0]!r}\n"
                for t, q in zip(truth.t_ns.tolist(), truth.quat_wxyz.tolist(), strict=True))
    )  # fmt: skip
    packed = tmp_path / f"coning.csv{suffix}"
    packed.write_bytes(COMPRESSORS[suffix](plain.read_bytes()))
    packed_tum = tmp_path / f"ref.tum{suffix}"
    packed_tum.write_bytes(COMPRESSORS[suffix](tum.read_bytes()))
    a, b = imuprop.read(plain), imuprop.read(packed)
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    np.testing.assert_array_equal(a.omega_b, b.omega_b)
    assert a.meta == b.meta
    assert find_reader(packed).format == "csv"
    assert _report(tmp_path, plain, tum, "plain") == _report(tmp_path, packed, packed_tum, "packed")


@pytest.mark.parametrize("suffix", list(COMPRESSORS))
def test_errors_in_compressed_logs_carry_line_numbers(tmp_path: Path, suffix: str) -> None:
    text = b"t_ns,gx_rad_s,gy_rad_s,gz_rad_s\n0,0.1,0.2,0.3\n5,0.4\n10,0.7,0.8,0.9\n"
    path = tmp_path / f"bad.csv{suffix}"
    path.write_bytes(COMPRESSORS[suffix](text))
    with pytest.raises(InputError, match=r"line 3: expected 4 fields as in the header, found 2"):
        imuprop.read(path)
    whitespace = tmp_path / f"ws.txt{suffix}"
    whitespace.write_bytes(COMPRESSORS[suffix](text.replace(b",", b" ")))
    with pytest.raises(InputError, match=r"line 3: expected 4 fields as in the header, found 2"):
        imuprop.read(whitespace)


def test_damaged_compressed_data_is_one_line(tmp_path: Path) -> None:
    whole = gzip.compress((SAMPLE_DATA / "coning.csv").read_bytes())
    path = tmp_path / "cut.csv.gz"
    path.write_bytes(whole[: len(whole) // 2])
    code, out = run_cli("compare", str(path))
    assert code == 1
    assert out.count("\n") == 1
    assert "cut.csv.gz: expected readable gz data" in out


# --- RepoIMU, skip_rows and a trailing empty field --------------------------------------

REPOIMU = (
    "Time (s);Vicon Orientation;;;;IMU Acceleration;;;IMU Gyroscope;;;IMU Magnetometer;;;\n"
    ";W;X;Y;Z;X;Y;Z;X;Y;Z;X;Y;Z;\n"
)


def test_repoimu_layout_with_skip_rows(tmp_path: Path) -> None:
    t = np.arange(1, 101) * 0.01
    q = attitude(t - t[0])
    rows = [
        f"{ti:.2f};{';'.join(f'{v:.9f}' for v in qi)};0.1;0.2;9.8;{OMEGA[0]};{OMEGA[1]};{OMEGA[2]};0.1;0.4;-0.9"
        for ti, qi in zip(t, q, strict=True)
    ]
    path = tmp_path / "TStick_Test.csv"
    path.write_text(REPOIMU + "\n".join(rows) + "\n")
    code, out = run_cli("compare", str(path))
    assert code == 1  # the group line is not a header of this table
    args = ("--skip-rows", "1", "--time-col", "0", "--time-unit", "s", "--gyro-cols", "8,9,10", "--gyro-unit", "rad/s")
    stream = imuprop.read(path, skip_rows=1, time_col="0", time_unit="s", gyro_cols=("8", "9", "10"), gyro_unit="rad/s")
    assert len(stream.meta["columns"]) == 14  # the header's trailing ';' is no column
    np.testing.assert_array_equal(stream.t_ns, np.arange(1, 101) * 10_000_000)
    np.testing.assert_array_equal(stream.omega_b[0], OMEGA)
    assert stream.reference is not None  # W and the X, Y, Z after it
    np.testing.assert_allclose(stream.reference.quat_wxyz, q, rtol=0, atol=1e-8)
    code, out = run_cli("compare", str(path), *args, "--report", str(tmp_path / "r.json"))
    assert code == 0, out
    assert json.loads((tmp_path / "r.json").read_text())["runs"][0]["drift"]["max_deg"] < 1e-5


def test_repoimu_rows_without_motion_capture_are_skipped(tmp_path: Path) -> None:
    rows = [f"{0.01 * (i + 1):.2f};{'1;0;0;0' if i % 3 else '0;0;0;0'};0;0;9.8;0.1;0.2;0.3;0;0;0" for i in range(30)]
    path = tmp_path / "gaps.csv"
    path.write_text(REPOIMU + "\n".join(rows) + "\n")
    stream = imuprop.read(path, skip_rows=1, time_col="0", time_unit="s", gyro_cols=("8", "9", "10"), gyro_unit="rad/s")
    assert stream.reference is not None
    assert len(stream.reference) == 20
    assert stream.reference.skipped_nonfinite == 10
    still = tmp_path / "static.csv"
    still.write_text(REPOIMU + "\n".join(r.replace("1;0;0;0", "0;0;0;0") for r in rows) + "\n")
    assert imuprop.read(still, skip_rows=1, time_col="0", time_unit="s", gyro_cols=("8", "9", "10"),
                        gyro_unit="rad/s").reference is None  # fmt: skip


def test_trailing_empty_field_in_every_row(tmp_path: Path) -> None:
    path = tmp_path / "trail.csv"
    path.write_text("t_s;gx_rad_s;gy_rad_s;gz_rad_s\n0;1;2;3;\n0.01;4;5;6;\n")
    stream = imuprop.read(path)
    np.testing.assert_array_equal(stream.omega_b, [[1, 2, 3], [4, 5, 6]])
    with pytest.raises(InputError, match="found only 3 line"):
        imuprop.read(path, skip_rows=5)


# --- missing units ------------------------------------------------------------------


def test_every_missing_unit_is_named_in_one_message(tmp_path: Path) -> None:
    path = tmp_path / "plain.csv"
    path.write_text("t,gx,gy,gz\n0.0,1,2,3\n0.01,1,2,3\n")
    code, out = run_cli("compare", str(path))
    assert code == 1
    assert out == (
        f"Error: {path}: time column 't' and gyro columns gx, gy, gz state no unit; "
        "pass --time-unit s|ms|us|ns and --gyro-unit rad/s|deg/s\n"
    )


# --- folders ------------------------------------------------------------------------


def test_a_folder_with_one_mcap_among_other_files_is_no_bag() -> None:
    with pytest.raises(InputError, match=r"holding coning.mcap among other files \(biased_still_start.csv"):
        find_reader(SAMPLE_DATA)


def test_a_folder_of_only_a_storage_file_is_read_as_a_bag_with_a_notice(tmp_path: Path) -> None:
    folder = tmp_path / "crashed"
    folder.mkdir()
    shutil.copy(SAMPLE_DATA / "coning.mcap", folder)
    stream = imuprop.read(folder)
    direct = imuprop.read(SAMPLE_DATA / "coning.mcap")
    np.testing.assert_array_equal(stream.t_ns, direct.t_ns)
    (notice,) = [e for e in stream.events if e.kind == "notice"]
    assert "no metadata.yaml; read as a ROS 2 bag from coning.mcap" in notice.detail
    code, out = run_cli("info", str(folder))
    assert code == 0
    assert "! notice:" in out


def test_a_folder_of_bags_lists_them(tmp_path: Path) -> None:
    for name in ("run1", "run2"):
        (tmp_path / name).mkdir()
        shutil.copy(SAMPLE_DATA / "coning.mcap", tmp_path / name)
    (tmp_path / "notes.txt").write_text("two runs\n")
    code, out = run_cli("compare", str(tmp_path))
    assert code == 1
    assert out.count("\n") == 1
    assert "found a directory of 2 bag(s): run1, run2; name one of them" in out
