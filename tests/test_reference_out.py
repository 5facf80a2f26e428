"""--reference-out: the reference as associated with the run, so that evo compares what imuprop compares.

Expected values from scipy's Slerp over the reference file's own rows and from the
TUM text of the run, parsed independently of imuprop's readers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from imuprop.cli import cli
from imuprop.reference import read_reference_file

RATE_HZ = 100.0


def invoke(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(cli, list(args))
    return res.exit_code, res.output


def read_tum(path: Path) -> tuple[list[str], NDArray[np.float64]]:
    """Stamps as written (text) and ``(N, 4)`` wxyz quaternions of a TUM file."""
    stamps, quats = [], []
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            continue
        fields = line.split()
        assert fields[1:4] == ["0", "0", "0"]
        stamps.append(fields[0])
        x, y, z, w = map(float, fields[4:8])
        quats.append((w, x, y, z))
    return stamps, np.array(quats)


def seconds_text(t_ns: NDArray[np.int64]) -> list[str]:
    return [f"{t // 1_000_000_000}.{t % 1_000_000_000:09d}" for t in t_ns.tolist()]


def angle(q_a: NDArray[np.float64], q_b: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(
        (Rotation.from_quat(q_a[:, [1, 2, 3, 0]]).inv() * Rotation.from_quat(q_b[:, [1, 2, 3, 0]])).magnitude()
    )


@pytest.fixture
def log_and_truth(tmp_path: Path) -> tuple[Path, NDArray[np.int64], NDArray[np.float64]]:
    log = tmp_path / "coning.csv"
    code, out = invoke("simulate", "coning", "-o", str(log), "--rate", str(RATE_HZ), "--duration", "6")
    assert code == 0, out
    data = np.loadtxt(log, delimiter=",", skiprows=1)
    return log, data[:, 0].astype(np.int64), data[:, 4:8]


def write_reference_tum(path: Path, t_ns: NDArray[np.int64], quat_wxyz: NDArray[np.float64]) -> Path:
    with path.open("w", encoding="utf-8") as fh:
        for s, (w, x, y, z) in zip(seconds_text(t_ns), quat_wxyz.tolist(), strict=True):
            fh.write(f"{s} 0 0 0 {x!r} {y!r} {z!r} {w!r}\n")
    return path


def test_reference_out_holds_the_run_stamps_where_associated(
    log_and_truth: tuple[Path, NDArray[np.int64], NDArray[np.float64]], tmp_path: Path
) -> None:
    log, t, truth = log_and_truth
    # A reference at 100 Hz, offset by 3 ms from the gyro stamps, starting later, ending earlier, with a hole.
    rows = np.r_[50:250, 300:550]
    ref_t, ref_q = t[rows] + 3_000_000, truth[rows]
    ref = write_reference_tum(tmp_path / "ref.tum", ref_t, ref_q)
    run_tum, gt_tum, gt_csv = tmp_path / "run.tum", tmp_path / "gt.tum", tmp_path / "gt.csv"
    code, out = invoke(
        "integrate", str(log), "--reference", str(ref), "-o", str(run_tum), "--reference-out", str(gt_tum)
    )
    assert code == 0, out
    run_stamps, _ = read_tum(run_tum)
    gt_stamps, gt_q = read_tum(gt_tum)
    # The gyro samples inside the reference's span and outside its hole (no slerp across 50 rows).
    inside = ((t >= ref_t[0]) & (t <= ref_t[199])) | ((t >= ref_t[200]) & (t <= ref_t[-1]))
    assert gt_stamps == seconds_text(t[inside])
    assert len(gt_stamps) == 199 + 249  # samples 51..249 and 301..549
    assert set(gt_stamps) <= set(run_stamps)  # stamps evo associates exactly
    assert len(run_stamps) == t.size - 51  # the run starts at the first sample the reference covers
    # Independently: scipy's slerp over each piece of the reference's rows at those stamps.
    assoc_t = t[inside]
    expected = np.empty((assoc_t.size, 4))
    for piece in (slice(0, 200), slice(200, None)):
        at = (assoc_t >= ref_t[piece][0]) & (assoc_t <= ref_t[piece][-1])
        slerp = Slerp((ref_t[piece] - t[0]) * 1e-9, Rotation.from_quat(ref_q[piece][:, [1, 2, 3, 0]]))
        expected[at] = slerp((assoc_t[at] - t[0]) * 1e-9).as_quat()[:, [3, 0, 1, 2]]
    assert np.max(angle(gt_q, expected)) < 1e-12
    # The CSV form holds the same rows, and reads back as a reference.
    code, out = invoke("integrate", str(log), "--reference", str(ref), "--reference-out", str(gt_csv))
    assert code == 0, out
    back = read_reference_file(gt_csv)
    assert seconds_text(back.t_ns) == gt_stamps
    np.testing.assert_array_equal(back.quat_wxyz, gt_q)


def test_a_sparse_reference_is_written_at_the_samples_on_its_rows(
    log_and_truth: tuple[Path, NDArray[np.int64], NDArray[np.float64]], tmp_path: Path
) -> None:
    log, t, truth = log_and_truth
    rows = np.arange(0, t.size, 10)  # 10 Hz: drift is measured at the samples on its rows only
    ref = write_reference_tum(tmp_path / "ref.tum", t[rows] + 1_000_000, truth[rows])
    gt = tmp_path / "gt.tum"
    code, out = invoke("compare", str(log), "--reference", str(ref), "--reference-out", str(gt), "--runs", "quat,euler")
    assert code == 0, out
    stamps, q = read_tum(gt)
    # The gyro sample 1 ms before each row; the first row's is before the run starts (it starts at the
    # first sample the reference covers, 10 ms) and the last row lies beyond the log's end.
    assert stamps == seconds_text(t[rows[1:-1]])
    # What drift is measured against there: the reference slerped to the sample, 1 ms before its row.
    slerp = Slerp((t[rows] + 1_000_000 - t[0]) * 1e-9, Rotation.from_quat(truth[rows][:, [1, 2, 3, 0]]))
    expected = slerp((t[rows[1:-1]] - t[0]) * 1e-9).as_quat()[:, [3, 0, 1, 2]]
    assert np.max(angle(q, expected)) < 1e-12
    assert np.min(angle(q, truth[rows[1:-1]])) > 1e-5  # not the rows' own values


def test_reference_out_without_a_reference_writes_nothing(tmp_path: Path) -> None:
    log = tmp_path / "still.csv"
    rows = ["t_ns,gx,gy,gz"] + [f"{k * 10_000_000},0.1,0,0" for k in range(100)]
    log.write_text("\n".join(rows) + "\n", encoding="utf-8")
    run, gt = tmp_path / "run.tum", tmp_path / "gt.tum"
    code, out = invoke("integrate", str(log), "--gyro-unit", "rad/s", "-o", str(run), "--reference-out", str(gt))
    assert code == 1
    assert out.strip().splitlines()[-1].startswith("Error: --reference-out: expected a reference to write, found none")
    assert not gt.exists()
    assert not run.exists()
    code, out = invoke("integrate", str(log), "--gyro-unit", "rad/s", "--reference-out", str(tmp_path / "gt.parquet"))
    assert code == 1
    assert "expected one of .tum, .csv" in out
