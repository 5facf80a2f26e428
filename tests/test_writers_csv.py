"""The CSV trajectory reads back bit for bit, by an independent reader (numpy)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imuprop import integrate, outputs
from imuprop.columns import columns
from imuprop.model import GyroStream
from imuprop.writers.csv import HEADER, write_columns


@pytest.mark.parametrize("rows", [outputs.FORMAT_ROWS, 7, 1])
def test_csv_columns_read_back_exactly(tmp_path: Path, rows: int, monkeypatch: pytest.MonkeyPatch) -> None:
    # 500 rows in one slice, in 72 slices of 7 (the last short) formatted on two threads, and one row a slice.
    monkeypatch.setattr(outputs, "FORMAT_ROWS", rows)
    rng = np.random.default_rng(3)
    n = 500
    t_ns = 1_400_000_000_000_000_000 + np.cumsum(rng.integers(4_000_000, 6_000_000, n)).astype(np.int64)
    traj = integrate(GyroStream(t_ns, rng.normal(0.0, 2.0, (n, 3)), "x.csv", "csv"), method="matrix")
    cols = columns(traj, rng.normal(size=n) * 1e-9)
    path = tmp_path / "out.csv"
    write_columns(path, cols)
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == [*HEADER, "error_deg", "orthogonality_error", "det_error"]
    back = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64)
    np.testing.assert_array_equal(np.array([int(ln.split(",", 1)[0]) for ln in lines[1:]]), cols.t_ns)
    np.testing.assert_array_equal(back[:, 1:5], cols.quat_wxyz)
    np.testing.assert_array_equal(back[:, 5:8], cols.rpy_deg)
    np.testing.assert_array_equal(back[:, 8], cols.near_gimbal_lock)
    assert cols.error_deg is not None
    np.testing.assert_array_equal(back[:, 9], cols.error_deg)
    np.testing.assert_array_equal(back[:, 10], cols.numerical["orthogonality_error"])
    np.testing.assert_array_equal(back[:, 11], cols.numerical["det_error"])


def test_every_double_reads_back_to_the_bit(tmp_path: Path) -> None:
    import pyarrow as pa

    rng = np.random.default_rng(11)
    special = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, np.nan, np.inf, -np.inf,
               1e-7, 1e-6, 0.1, 1.0, 1e15, 1e16, 1e21, 1e22, 123456789012345678.0]  # fmt: skip
    # any bit pattern but NaN payloads, and normals over every decade
    bits = rng.integers(0, 2**64, 200_000, dtype=np.uint64).view(np.float64)
    values = np.concatenate(
        [special, bits[~np.isnan(bits)], rng.normal(size=20_000) * 10.0 ** rng.integers(-300, 300, 20_000)]
    )
    path = tmp_path / "floats.csv"
    outputs.write_table(path, "x,k", [pa.array(values), pa.array(np.arange(values.size, dtype=np.int64))])
    lines = path.read_text().splitlines()[1:]
    back = np.array([float(line.split(",")[0]) for line in lines])
    same = (back.view(np.uint64) == values.view(np.uint64)) | (np.isnan(back) & np.isnan(values))
    assert same.all(), [lines[i] for i in np.flatnonzero(~same)[:5]]
    assert [int(line.split(",")[1]) for line in lines] == list(range(values.size))
    # shortest: no text has more digits than Python's repr, the shortest that reads back
    digits = [sum(c.isdigit() for c in t.split("e")[0].lstrip("-0.")) for t in (ln.split(",")[0] for ln in lines)]
    shortest = [sum(c.isdigit() for c in repr(float(v)).split("e")[0].lstrip("-0.")) for v in values]
    assert all(d <= s for d, s in zip(digits, shortest, strict=True))


def test_slices_on_threads_write_the_bytes_of_one_slice(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    n = 3001
    traj = integrate(GyroStream(np.arange(n, dtype=np.int64) * 5_000_000, rng.normal(size=(n, 3)), "x.csv", "csv"))
    cols = columns(traj, None)
    write_columns(tmp_path / "whole.csv", cols)
    monkeypatch.setattr(outputs, "FORMAT_ROWS", 64)
    write_columns(tmp_path / "sliced.csv", cols)
    whole = (tmp_path / "whole.csv").read_bytes()
    assert whole.count(b"\n") == n + 1
    assert (tmp_path / "sliced.csv").read_bytes() == whole


def test_tum_lines_hold_every_stamp_to_the_ns_and_every_quaternion_to_the_bit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from decimal import Decimal

    from imuprop.writers.tum import write_rows

    monkeypatch.setattr(outputs, "FORMAT_ROWS", 5)  # several slices, on two threads
    rng = np.random.default_rng(8)
    extremes = [np.iinfo(np.int64).min, -1_500_000_001, -1, 0, 1, 999_999_999, np.iinfo(np.int64).max]
    t_ns = np.r_[np.array(extremes, dtype=np.int64), 1_700_000_000_000_000_000 + rng.integers(0, 10**12, 20)]
    quat = rng.normal(size=(t_ns.size, 4))
    path = tmp_path / "run.tum"
    write_rows(path, t_ns, quat, "quat/exp/cubic")
    lines = path.read_text().splitlines()
    assert lines[0] == "# imuprop quat/exp/cubic: t_s tx ty tz qx qy qz qw (q_ib, body to world)"
    rows = [ln.split(" ") for ln in lines[1:]]
    assert all(len(r) == 8 and r[1:4] == ["0", "0", "0"] for r in rows)
    assert all(len(r[0].split(".")[1]) == 9 for r in rows)  # nine decimals, never an exponent
    assert [int(Decimal(r[0]) * 10**9) for r in rows] == t_ns.tolist()
    back = np.array([[float(v) for v in r[4:]] for r in rows])
    np.testing.assert_array_equal(back, quat[:, [1, 2, 3, 0]])


def test_a_full_disk_is_the_writers_one_line_error_and_leaves_the_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from imuprop import writers
    from imuprop.errors import OutputError
    from imuprop.pipeline import run

    n = 50
    result = run(GyroStream(np.arange(n, dtype=np.int64) * 5_000_000, np.full((n, 3), 0.1), "x.csv", "csv"))
    target = tmp_path / "out.csv"
    target.write_text("previous\n")
    written: list[int] = []
    real_open = Path.open

    class Full:
        """The temporary file of a disk that fills after the header line."""

        def __init__(self, fh: Any) -> None:
            self.fh = fh

        def write(self, data: bytes) -> int:
            if written:
                raise OSError(errno.ENOSPC, "No space left on device")
            written.append(len(data))
            return int(self.fh.write(data))

        def __getattr__(self, name: str) -> Any:
            return getattr(self.fh, name)

        def __enter__(self) -> Full:
            return self

        def __exit__(self, *exc: object) -> None:
            self.fh.close()

    def full_open(self: Path, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        fh = real_open(self, mode, *args, **kwargs)
        return Full(fh) if "w" in mode and self.parent == tmp_path and self != target else fh

    monkeypatch.setattr(Path, "open", full_open)
    with pytest.raises(OutputError, match=r"out\.csv: cannot write: No space left on device"):
        writers.write(target, result)
    assert len(written) == 1  # the header was written, then the disk was full
    assert target.read_text() == "previous\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
