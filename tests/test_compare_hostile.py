"""compare against references that mislead: sparse ones, ones with too few rows."""

from __future__ import annotations

from pathlib import Path
from typing import TypeAlias

import numpy as np
import pytest
from numpy.typing import NDArray

from imuprop import simulate
from imuprop.errors import ReferenceDataError
from imuprop.model import GyroStream
from imuprop.pipeline import run
from imuprop.reference import load_reference
from imuprop.textreport import format_compare

SEC = 1_000_000_000


def tum_file(path: Path, t_ns: NDArray[np.int64], quat_wxyz: NDArray[np.float64]) -> Path:
    """A TUM file (t in s, position, qx qy qz qw) of the given rows."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, q in zip(t_ns.tolist(), quat_wxyz, strict=True):
        lines.append(f"{t // SEC}.{t % SEC:09d} 0 0 0 {float(q[1])!r} {float(q[2])!r} {float(q[3])!r} {float(q[0])!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


Coning: TypeAlias = tuple[simulate.SimulatedMotion, GyroStream]


@pytest.fixture(scope="module")
def coning() -> Coning:
    m = simulate.motion("coning", rate_hz=200.0, duration_s=5.0)
    return m, simulate.to_stream(m)


def test_a_sparse_reference_is_compared_at_its_own_rows(tmp_path: Path, coning: Coning) -> None:
    m, stream = coning
    every = 50  # 4 Hz against 200 Hz gyro samples
    sparse = load_reference(tum_file(tmp_path / "sparse.tum", m.t_ns[::every], m.quat_wxyz[::every]), log=stream)
    dense = load_reference(tum_file(tmp_path / "dense.tum", m.t_ns, m.quat_wxyz), log=stream)
    a = run(stream, reference=sparse).report
    b = run(stream, reference=dense).report
    assert b.reference is not None
    assert b.reference.drift_at == "gyro_samples"
    assert a.reference is not None
    assert a.reference.drift_at == "reference_stamps"
    assert a.reference.drift_samples == len(m.t_ns[::every])
    da, db = a.runs[0].drift, b.runs[0].drift
    assert da is not None
    assert db is not None
    # The integration error is small everywhere: at the reference's rows it is the dense figure there.
    assert db.max_deg < 1e-4
    assert da.max_deg <= db.max_deg
    assert da.final_deg == pytest.approx(db.final_deg, rel=1e-9, abs=1e-12)
    assert "drift is measured at the 21 gyro samples on its rows" in format_compare(a)


@pytest.mark.parametrize("rows", [[0], [0, 999]])
def test_a_reference_of_one_comparison_or_none_is_an_error(tmp_path: Path, coning: Coning, rows: list[int]) -> None:
    m, stream = coning
    ref = load_reference(tum_file(tmp_path / "few.tum", m.t_ns[rows], m.quat_wxyz[rows]), log=stream)
    with pytest.raises(ReferenceDataError, match=f"besides the alignment one, found {len(rows) - 1}"):
        run(stream, reference=ref)


def test_three_reference_rows_give_two_comparisons(tmp_path: Path, coning: Coning) -> None:
    m, stream = coning
    rows = [0, 400, 999]
    ref = load_reference(tum_file(tmp_path / "three.tum", m.t_ns[rows], m.quat_wxyz[rows]), log=stream)
    report = run(stream, reference=ref).report
    assert report.reference is not None
    assert report.reference.drift_samples == 3
    assert report.runs[0].drift is not None
    assert report.runs[0].drift.max_deg < 1e-4
