"""Reference files and topics: every layout gives the orientations that were written into it."""

from __future__ import annotations

from pathlib import Path
from typing import TypeAlias

import numpy as np
import pytest
from numpy.typing import NDArray

import imuprop
from imuprop import simulate
from imuprop.errors import InputError, ReferenceDataError, UnitsError
from imuprop.reference import load_reference, read_reference_file

T0_NS = 1_403_715_524_907_143_168  # a EuRoC epoch stamp: not representable in float64
#: the simulated motion's stamps and its orientations (w, x, y, z)
Truth: TypeAlias = tuple[NDArray[np.int64], NDArray[np.float64]]


@pytest.fixture
def truth() -> Truth:
    m = simulate.motion("euler-sine", rate_hz=50.0, duration_s=2.0, t0_ns=T0_NS)
    return m.t_ns, m.quat_wxyz


def _rows(t_ns: NDArray[np.int64], q: NDArray[np.float64], order: str, t_text: list[str] | None = None) -> list[str]:
    idx = {"w": 0, "x": 1, "y": 2, "z": 3}
    times = t_text if t_text is not None else [str(int(t)) for t in t_ns]
    return [",".join([t, *(repr(float(qi[idx[a]])) for a in order)]) for t, qi in zip(times, q, strict=True)]


def _seconds(t_ns: NDArray[np.int64]) -> list[str]:
    return [f"{int(t) // 10**9}.{int(t) % 10**9:09d}" for t in t_ns]


def test_euroc_ground_truth_layout(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    header = (
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
        "b_w_RS_S_x [rad s^-1]"
    )
    pairs = zip(t_ns, q.tolist(), strict=True)
    lines = [f"{int(t)},1.5,2.5,0.5,{qi[0]!r},{qi[1]!r},{qi[2]!r},{qi[3]!r},0.01" for t, qi in pairs]
    path = tmp_path / "gt.csv"
    path.write_text("\n".join([header, *lines]) + "\n")
    ref = read_reference_file(path)
    np.testing.assert_array_equal(ref.t_ns, t_ns)  # exact nanoseconds
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)
    assert ref.skipped_nonfinite == 0
    assert ref.source == str(path)


def test_quaternion_order_named_in_the_header(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(["t_ns,qx,qz,qw,qy", *_rows(t_ns, q, "xzwy")]) + "\n")
    ref = read_reference_file(path)
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)
    np.testing.assert_array_equal(ref.t_ns, t_ns)


def test_bare_wxyz_columns_with_seconds(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    path = tmp_path / "ref.csv"
    rows = [r.replace(",", ";") for r in _rows(t_ns, q, "zyxw", _seconds(t_ns))]
    path.write_text("\n".join(["time [s];Z;Y;X;W", *rows]))
    ref = read_reference_file(path)
    np.testing.assert_array_equal(ref.t_ns, t_ns)  # decimal seconds to ns, exactly
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)


def test_columns_named_by_option(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    path = tmp_path / "ref.csv"
    rows = _rows(t_ns, q, "yzxw", [str((int(t) - T0_NS) // 1000) for t in t_ns])
    path.write_text("\n".join(["when,a,b,c,d", *rows]) + "\n")
    with pytest.raises(ReferenceDataError, match=r"expected quaternion columns .* found columns when, a, b, c, d"):
        read_reference_file(path)
    with pytest.raises(UnitsError, match=r"time_unit='s\|ms\|us\|ns'"):
        read_reference_file(path, cols=["d", "c", "a", "b"], time_col="when")
    ref = read_reference_file(path, cols=["d", "c", "a", "b"], time_col="when", time_unit="us")
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)
    np.testing.assert_array_equal(ref.t_ns, t_ns - T0_NS)
    with pytest.raises(InputError, match="expected 4 columns"):
        read_reference_file(path, cols=["d", "c", "a"], time_col="when", time_unit="us")
    with pytest.raises(InputError, match="'e' not found"):
        read_reference_file(path, cols=["d", "c", "a", "e"], time_col="when", time_unit="us")


@pytest.mark.parametrize("comment", ["", "# timestamp tx ty tz qx qy qz qw\n"])
def test_tum(tmp_path: Path, truth: Truth, comment: str) -> None:
    t_ns, q = truth
    pairs = zip(_seconds(t_ns), q.tolist(), strict=True)
    lines = [f"{s} 0.1 0.2 0.3 {qi[1]!r} {qi[2]!r} {qi[3]!r} {qi[0]!r}" for s, qi in pairs]
    path = tmp_path / "ref.txt"
    path.write_text(comment + "\n".join(lines) + "\n")
    ref = read_reference_file(path)
    np.testing.assert_array_equal(ref.t_ns, t_ns)
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)


def test_nan_rows_are_skipped_and_counted(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    rows = _rows(t_ns, q, "wxyz")
    bad = [3, 4, 5, 40]
    for i in bad:
        cells = rows[i].split(",")
        cells[2] = "nan" if i != 40 else ""
        rows[i] = ",".join(cells)
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(["t [ns],qw,qx,qy,qz", *rows]) + "\n")
    ref = read_reference_file(path)
    keep = np.setdiff1d(np.arange(t_ns.size), bad)
    assert ref.skipped_nonfinite == len(bad)
    np.testing.assert_array_equal(ref.t_ns, t_ns[keep])
    np.testing.assert_allclose(ref.quat_wxyz, q[keep], atol=1e-15)


def test_repeated_and_out_of_order_stamps_are_counted(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    rows = _rows(t_ns, q, "wxyz")
    # rows 10 and 11 swapped (one step back), row 30 written twice, and row 40 again with another orientation
    rows[10], rows[11] = rows[11], rows[10]
    flipped = _rows(t_ns[40:41], -q[40:41], "wxyz")[0]
    stored = [*rows[:31], rows[30], *rows[31:41], flipped, *rows[41:]]
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(["t_ns,qw,qx,qy,qz", *stored]) + "\n")
    ref = read_reference_file(path)
    assert ref.unsorted == 1
    assert ref.dropped_duplicates == 2
    np.testing.assert_array_equal(ref.t_ns, t_ns)
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)  # the first row of each stamp is kept
    clean = tmp_path / "clean.csv"
    clean.write_text("\n".join(["t_ns,qw,qx,qy,qz", *_rows(t_ns, q, "wxyz")]) + "\n")
    assert (read_reference_file(clean).unsorted, read_reference_file(clean).dropped_duplicates) == (0, 0)


def test_the_report_and_its_text_say_what_the_reference_reader_dropped(tmp_path: Path) -> None:
    from imuprop.pipeline import run
    from imuprop.textreport import format_summary

    m = simulate.motion("euler-sine", rate_hz=100.0, duration_s=3.0)
    rows = _rows(m.t_ns, m.quat_wxyz, "wxyz")
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(["t_ns,qw,qx,qy,qz", rows[0], *rows, rows[5], rows[-1]]) + "\n")
    report = run(simulate.to_stream(m).replace(reference=None), reference=read_reference_file(path)).report
    block = report.to_dict()["reference"]
    assert (block["dropped_duplicates"], block["unsorted"]) == (3, 1)
    assert block["samples"] == len(m)
    text = format_summary(report)
    assert "3 rows repeating a stamp dropped" in text
    assert "rows sorted by time (1 step back)" in text


def test_a_file_of_nan_orientations_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "ref.csv"
    path.write_text("t [ns],qw,qx,qy,qz\n1,nan,nan,nan,nan\n2,nan,0,0,0\n")
    with pytest.raises(ReferenceDataError, match=r"expected finite orientations .* found none in 2 rows"):
        read_reference_file(path)


def test_the_log_itself_as_reference(tmp_path: Path, truth: Truth) -> None:
    t_ns, q = truth
    path = tmp_path / "log.csv"
    pairs = zip(t_ns, q.tolist(), strict=True)
    lines = [f"{int(t)},0.1,0.2,0.3,{qi[0]!r},{qi[1]!r},{qi[2]!r},{qi[3]!r}" for t, qi in pairs]
    path.write_text("\n".join(["t [ns],gx [rad/s],gy [rad/s],gz [rad/s],qw,qx,qy,qz", *lines]) + "\n")
    stream = imuprop.read(path)
    ref = load_reference(str(path), log=str(path), stream=stream)
    assert ref is stream.reference
    np.testing.assert_allclose(ref.quat_wxyz, q, atol=1e-15)
    # the path alone reads the same quaternion columns
    np.testing.assert_allclose(load_reference(str(path), log=str(path)).quat_wxyz, q, atol=1e-15)

    plain = tmp_path / "plain.csv"
    plain.write_text("t [ns],gx [rad/s],gy [rad/s],gz [rad/s]\n1,0,0,0\n2,0,0,0\n")
    with pytest.raises(ReferenceDataError, match="the log itself, expected quaternion columns"):
        load_reference(plain, log=imuprop.read(plain))


def test_a_missing_reference_is_an_input_error(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("t [ns],gx [rad/s],gy [rad/s],gz [rad/s]\n1,0,0,0\n2,0,0,0\n")
    with pytest.raises(InputError, match="no such file, and no bag or MCAP log"):
        load_reference("/pose", log=str(log))
    with pytest.raises(InputError, match="no such file"):
        read_reference_file(tmp_path / "absent.csv")


@pytest.mark.realdata
def test_euroc_ground_truth_file(realdata: Path) -> None:
    ref = read_reference_file(realdata / "euroc-v1_02/groundtruth/V102_groundtruth.csv")
    assert len(ref) == 16702  # README: 200 Hz, 16 702 rows
    assert ref.t_ns[0] == 1403715524907143168
    assert ref.skipped_nonfinite == 0
    first = np.array([0.161996, 0.789985, -0.205376, 0.554528])
    np.testing.assert_allclose(ref.quat_wxyz[0], first / np.linalg.norm(first), atol=1e-15)
    assert (ref.t_ns[-1] - ref.t_ns[0]) / 1e9 == pytest.approx(83.5, abs=0.05)


@pytest.mark.realdata
def test_a_topic_of_the_log(realdata: Path) -> None:
    bag = realdata / "ros1-imu_tools/ardrone_imu.bag"
    ref = load_reference("/ardrone/imu", log=str(bag), topic_options={"time_source": "header"})
    assert len(ref) + ref.skipped_nonfinite <= 4308
    assert len(ref) > 4000
    np.testing.assert_allclose(np.linalg.norm(ref.quat_wxyz, axis=1), 1.0, atol=1e-9)


def test_a_reference_at_its_own_stamps_is_its_rows_with_the_slerps_signs(truth: Truth) -> None:
    from imuprop import so3
    from imuprop.model import OrientationSeries
    from imuprop.reference import associate

    t_ns, q = truth
    q = q.copy()
    q[7] *= -1.0  # the other of a row's two quaternions: the short arc from row 6 flips it back
    q[20] *= 1.0 + 1e-9  # a row a little off unit
    ref = OrientationSeries(t_ns, q, "ref.csv")
    got = associate(ref, t_ns)
    # What the slerp between neighbouring rows gives at each row's stamp: u = 0 at the first, 1 after.
    lo, hi = np.r_[0, np.arange(t_ns.size - 1)], np.r_[1, np.arange(1, t_ns.size)]
    slerped = so3.quat_slerp(q[lo], q[hi], np.r_[0.0, np.ones(t_ns.size - 1)])
    np.testing.assert_allclose(got, slerped, rtol=0, atol=2e-16)
    np.testing.assert_allclose(got[7], -q[7], rtol=0, atol=2e-16)
    np.testing.assert_array_equal(np.abs(np.linalg.norm(got, axis=1) - 1.0) < 2e-16, True)
    # Stamps between the rows are slerped as before.
    mid = t_ns[:-1] + (t_ns[1:] - t_ns[:-1]) // 2
    halves = associate(ref, mid)
    np.testing.assert_allclose(halves, so3.quat_slerp(q[:-1], q[1:], (mid - t_ns[:-1]) / (t_ns[1:] - t_ns[:-1])))


@pytest.mark.parametrize("beyond", [0, 7], ids=["every-sample", "gyro-beyond-both-ends"])
def test_a_reference_at_its_own_stamps_is_its_rows_the_slerp_would_give(beyond: int) -> None:
    from imuprop import so3
    from imuprop.model import OrientationSeries
    from imuprop.reference import associate

    rng = np.random.default_rng(5)
    n = 500
    t_ref = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(4_000_000, 6_000_000, n)).astype(np.int64)
    q = rng.normal(size=(n, 4))
    q[::3] *= -1.0  # sign flips between rows: the rows must come back on the short arc, as the slerp takes them
    ref = OrientationSeries(t_ref, q / np.linalg.norm(q, axis=1, keepdims=True), "ref")
    step = np.int64(5_000_000)
    t_ns = np.concatenate(
        [t_ref[0] - step * np.arange(beyond, 0, -1), t_ref, t_ref[-1] + step * np.arange(1, beyond + 1)]
    )
    got = associate(ref, t_ns, max_gap_ns=10**7)
    inside = got[beyond : beyond + n]
    assert np.isnan(got[:beyond]).all()
    assert np.isnan(got[beyond + n :]).all()
    # The slerp between each row and the next, at u = 0 for the first and u = 1 for the others.
    lo, hi = np.r_[0, np.arange(n - 1)], np.r_[1, np.arange(1, n)]
    slerped = so3.quat_slerp(ref.quat_wxyz[lo], ref.quat_wxyz[hi], np.r_[0.0, np.ones(n - 1)])
    np.testing.assert_allclose(inside, slerped, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.abs(inside), np.abs(ref.quat_wxyz), rtol=0, atol=1e-15)


def test_a_quaternion_too_large_to_square_is_refused_without_a_warning(tmp_path: Path) -> None:
    """Its norm overflows to inf, which is not unit: the one-line error, and no numpy warning beside it."""
    import warnings

    path = tmp_path / "big.csv"
    path.write_text("t_ns,qw,qx,qy,qz\n0,1,0,0,0\n5000000,1e308,1e308,0,0\n10000000,1,0,0,0\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (overflow) would be an exception here
        with pytest.raises(InputError, match=r"expected unit quaternions, found norm inf in data row 2"):
            read_reference_file(path)
