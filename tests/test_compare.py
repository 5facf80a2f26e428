"""compare: runs against a reference (simulated truth, EuRoC ground truth), bias modes, the text report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

import imuprop
from imuprop import simulate, so3
from imuprop.errors import ConfigError, ReferenceDataError
from imuprop.model import GyroStream, OrientationSeries
from imuprop.options import DEFAULT_RUNS, RunSpec, parse_runs, parse_time_offset_ns
from imuprop.pipeline import run
from imuprop.reference import load_reference, read_reference_file
from imuprop.textreport import LARGE_DRIFT_DEG, format_compare, format_table

BIAS = np.array([-0.0022, 0.0207, 0.0758])  # rad/s: the EuRoC excerpt's, documented
SEC = 1_000_000_000


def _sim(name: str = "euler-sine", **kw: object) -> tuple[simulate.SimulatedMotion, GyroStream]:
    m = simulate.motion(name, **kw)  # type: ignore[arg-type]
    return m, simulate.to_stream(m)


def test_default_runs_are_every_method_with_its_default_solver() -> None:
    from imuprop.options import DEFAULT_OMEGA, default_solver

    assert [r.method for r in DEFAULT_RUNS] == ["quat", "matrix", "euler"]
    for r in DEFAULT_RUNS:
        assert r.solver == default_solver(r.method)
        assert r.omega == DEFAULT_OMEGA
    assert parse_runs("quat/exp/cubic, euler") == (
        RunSpec("quat", "exp", "cubic"),
        RunSpec("euler", default_solver("euler"), DEFAULT_OMEGA),
    )
    assert parse_runs("default") == DEFAULT_RUNS
    with pytest.raises(ConfigError, match="unknown method"):
        parse_runs("quaternion/exp/cubic")
    # A bad solver or ω model is named as what it is in the runs list, not as an option of its own.
    with pytest.raises(ConfigError, match=r"runs 'quat/rk5': unknown solver 'rk5'; expected one of exp, rk4, forward"):
        parse_runs("quat, quat/rk5")
    with pytest.raises(ConfigError, match=r"runs 'quat/exp/bogus': unknown omega 'bogus'; expected one of zoh,"):
        parse_runs("quat/exp/bogus")


def test_forward_euler_defaults_to_the_zero_order_hold() -> None:
    # Forward Euler reads ω only at each interval's start, so every ω model gives the same step:
    # the integrator accepts zoh only, and a spec that names no ω model must not pick cubic.
    assert RunSpec.parse("quat/forward") == RunSpec("quat", "forward", "zoh")
    assert RunSpec.with_defaults(solver="forward") == RunSpec("quat", "forward", "zoh")
    assert RunSpec.with_defaults("euler", "forward") == RunSpec("euler", "forward", "zoh")
    assert RunSpec.with_defaults("matrix") == RunSpec("matrix", "exp", "cubic")
    assert RunSpec.with_defaults(solver="rk4") == RunSpec("quat", "rk4", "cubic")
    assert RunSpec.parse("quat/forward/cubic") == RunSpec("quat", "forward", "cubic")  # named: kept, and refused
    _, stream = _sim("constant", duration_s=2.0, rate_hz=100.0, rate_rad_s=0.5)
    result = run(stream, runs=["quat/forward", "matrix/forward"])
    assert [o.trajectory.label for o in result.runs] == ["quat/forward/zoh", "matrix/forward/zoh"]
    with pytest.raises(ConfigError, match="would change nothing"):
        run(stream, runs=["quat/forward/cubic"])


def test_drift_figures_match_an_independent_computation() -> None:
    m, stream = _sim(duration_s=10.0)
    result = run(stream, runs=["quat/exp/linear"])
    out = result.runs[0]
    # scipy: the magnitude of R_true⁻¹·R_run at every sample
    est = Rotation.from_quat(so3.wxyz_to_xyzw(out.trajectory.quat_wxyz))
    true = Rotation.from_quat(so3.wxyz_to_xyzw(m.quat_wxyz))
    err = np.degrees((true.inv() * est).magnitude())
    d = out.result.drift
    assert d is not None
    assert d.against == "reference"
    assert d.final_deg == pytest.approx(err[-1], rel=1e-6)
    assert d.max_deg == pytest.approx(err.max(), rel=1e-6)
    assert d.rms_deg == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-6)
    assert d.rate_deg_per_min == pytest.approx(err[-1] / (10.0 / 60.0), rel=1e-6)
    assert out.error_deg is not None
    np.testing.assert_allclose(out.error_deg, err, rtol=1e-6, atol=1e-12)


def test_constant_rate_is_integrated_exactly() -> None:
    # A constant ω: the exponential update is the exact solution, the error is round-off.
    _, stream = _sim("constant", duration_s=20.0, axis=(0.3, -0.5, 0.8), rate_rad_s=2.0)
    d = run(stream, runs=["quat/exp/zoh"]).runs[0].result.drift
    assert d is not None
    assert d.max_deg < 1e-9


@pytest.mark.parametrize(("spec", "order"), [("quat/exp/zoh", 1), ("quat/exp/linear", 2), ("quat/exp/cubic", 4)])
def test_best_run_error_is_its_discretisation_error(spec: str, order: int) -> None:
    # Halving the step divides the error by 2^order, the ω model's order (docs/kinematics.md).
    errors = []
    for rate in (200.0, 400.0):
        _, stream = _sim(duration_s=20.0, rate_hz=rate)
        d = run(stream, runs=[spec]).runs[0].result.drift
        assert d is not None
        errors.append(d.max_deg)
    assert errors[0] / errors[1] == pytest.approx(2.0**order, rel=0.15)


@pytest.mark.parametrize(("spec", "order"), [("quat/exp/zoh", 1), ("quat/exp/linear", 2), ("quat/exp/cubic", 4)])
def test_the_error_against_the_truth_is_the_distance_to_the_converged_solution(spec: str, order: int) -> None:
    # The same scheme at 16× the rate is off the true solution by 16^-order of the 200 Hz error, so the 200 Hz
    # run's distance to it is its error against the closed-form truth to within that fraction.
    m, stream = _sim(duration_s=20.0, rate_hz=200.0)
    fine_m, fine = _sim(duration_s=20.0, rate_hz=3200.0)
    idx = np.searchsorted(fine_m.t_ns, m.t_ns)
    np.testing.assert_array_equal(fine_m.t_ns[idx], m.t_ns)
    coarse = run(stream, runs=[spec]).runs[0]
    converged = run(fine, runs=[spec]).runs[0].trajectory.quat_wxyz[idx]
    assert coarse.result.drift is not None
    to_converged = float(np.degrees(so3.geodesic_angle(coarse.trajectory.quat_wxyz, converged)).max())
    assert abs(to_converged / coarse.result.drift.max_deg - 1.0) <= 1.5 * 16.0**-order


def test_zero_order_hold_error_matches_an_independent_scipy_integration() -> None:
    # ω_k held over [t_k, t_k+1] has the exact step exp(ω_k·dt_k): composed with scipy, one step at a time.
    m, stream = _sim(duration_s=20.0, rate_hz=200.0)
    d = run(stream, runs=["quat/exp/zoh"]).runs[0].result.drift
    assert d is not None
    steps = Rotation.from_rotvec(m.omega_b[:-1] * (np.diff(m.t_ns) * 1e-9)[:, None])
    r = Rotation.from_quat(so3.wxyz_to_xyzw(m.quat_wxyz[0]))
    held = [r]
    for k in range(len(steps)):
        r = r * steps[k]
        held.append(r)
    truth = Rotation.from_quat(so3.wxyz_to_xyzw(m.quat_wxyz))
    err = np.degrees((truth.inv() * Rotation.concatenate(held)).magnitude())
    assert d.max_deg == pytest.approx(err.max(), rel=1e-9)
    assert d.final_deg == pytest.approx(err[-1], rel=1e-9)
    assert d.max_deg > 1.0  # first order at 200 Hz: far above round-off


def test_fit_bias_in_the_pipeline_recovers_the_injected_bias() -> None:
    m, stream = _sim(duration_s=10.0, bias_rad_s=BIAS)
    result = run(stream, runs=["quat/exp/cubic", "euler/rk4/cubic"], bias="fit")
    assert result.report.bias.mode == "fit"
    np.testing.assert_allclose(result.report.bias.rad_s, BIAS, atol=1e-6)
    np.testing.assert_array_equal(result.bias_rad_s, result.report.bias.rad_s)
    for o in result.runs:
        assert o.result.drift is not None
        assert o.result.drift.max_deg < 1e-4
    report = result.report.to_dict()
    assert report["bias"]["samples"] == len(m)
    assert report["bias"]["fit_run"] == "quat/exp/cubic"


def test_static_bias_in_the_pipeline_and_its_intervals() -> None:
    m, stream = _sim("coning", duration_s=8.0, still_s=3.0, bias_rad_s=BIAS)
    report = run(stream, bias="static").report.to_dict()
    assert report["bias"]["mode"] == "static"
    np.testing.assert_allclose(report["bias"]["rad_s"], BIAS, atol=1e-12)
    ((t0, t1),) = report["bias"]["still_intervals_ns"]
    assert m.t_ns[0] <= t0 < t1 < m.t_ns[0] + 3 * SEC


def test_given_bias_string_and_none_differ_by_the_bias() -> None:
    _, stream = _sim(duration_s=10.0, bias_rad_s=BIAS)
    given = run(stream, bias="-0.0022,0.0207,0.0758").runs[0].result.drift
    none = run(stream, bias="none").runs[0].result.drift
    assert given is not None
    assert none is not None
    assert given.max_deg < 0.01
    assert none.final_deg > 20.0  # |b|·t ≈ 0.079 rad/s · 10 s


def test_alignment_starts_at_the_first_covered_sample() -> None:
    m, stream = _sim(duration_s=6.0)
    late = m.t_ns >= m.t_ns[0] + 2 * SEC
    ref = OrientationSeries(m.t_ns[late], m.quat_wxyz[late], source="truth")
    result = run(stream, runs=["quat/exp/cubic"], reference=ref)
    k0 = int(np.argmax(late))
    assert len(result.stream) == len(m) - k0
    assert result.stream.t_ns[0] == m.t_ns[k0]
    np.testing.assert_allclose(result.runs[0].trajectory.quat_wxyz[0], m.quat_wxyz[k0], atol=1e-15)
    report = result.report.to_dict()
    assert report["reference"]["outside_span"] == k0
    assert report["alignment"] == {
        "mode": "initial",
        "t_ns": int(m.t_ns[k0]),
        "quat_wxyz": [float(v) for v in m.quat_wxyz[k0]],
        "excluded_before": k0,
    }
    assert report["runs"][0]["drift"]["max_deg"] < 1e-5
    # --align none starts the whole stream from --initial: rolled 30° from the truth's identity start,
    # the run is q0 ⊗ q_true(t), so the error is q0 itself: 30° of tilt at every sample
    assert m.quat_wxyz[0] == pytest.approx([1.0, 0.0, 0.0, 0.0])
    unaligned = run(stream, runs=["quat/exp/cubic"], reference=ref, align="none", initial="30,0,0")
    assert len(unaligned.stream) == len(m)
    drift = unaligned.runs[0].result.drift
    assert drift is not None
    assert drift.final_deg == pytest.approx(30.0, abs=1e-6)
    assert drift.max_deg == pytest.approx(30.0, abs=1e-6)
    assert drift.tilt["max_deg"] == pytest.approx(30.0, abs=1e-6)
    assert drift.heading["max_deg"] == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ConfigError, match="contradicts align='initial'"):
        run(stream, reference=ref, align="initial", initial="10,0,0")


def test_time_offset_shifts_the_reference() -> None:
    m, stream = _sim(duration_s=5.0)
    shifted = OrientationSeries(m.t_ns + 100 * SEC, m.quat_wxyz, source="late.csv")
    with pytest.raises(ReferenceDataError, match=r"late.csv: expected a reference overlapping the gyro log"):
        run(stream, reference=shifted)
    d = run(stream, runs=["quat/exp/cubic"], reference=shifted, time_offset_ns=-100 * SEC).runs[0].result.drift
    same = run(stream, runs=["quat/exp/cubic"]).runs[0].result.drift
    assert d == same


def test_time_offset_text_is_read_exactly_to_the_nanosecond() -> None:
    # 1234567890.123456789 s is not a float64: through float seconds it would end in ...456717 or so.
    assert parse_time_offset_ns("1234567890.123456789") == 1_234_567_890_123_456_789
    assert parse_time_offset_ns("-0.25") == -250_000_000
    assert parse_time_offset_ns(" +1.5e-3 ") == 1_500_000
    assert parse_time_offset_ns("0.0000000015") == 2  # half a nanosecond rounds away from zero
    assert parse_time_offset_ns("-0.0000000015") == -2
    assert parse_time_offset_ns("0") == 0
    assert parse_time_offset_ns("9.223372036854775807") == 9_223_372_037  # seconds, not ns
    assert parse_time_offset_ns("9223372036.854775807") == np.iinfo(np.int64).max
    for bad in ("nan", "inf", "-inf", "1e30", "9223372036.854775808", "1e999999999", "", "1,5", "0x10", "s"):
        with pytest.raises(ConfigError, match="time_offset"):
            parse_time_offset_ns(bad)


def test_a_time_offset_that_leaves_the_int64_range_is_an_error_not_a_wraparound() -> None:
    m, stream = _sim(duration_s=2.0, t0_ns=2 * 10**18)
    ref = OrientationSeries(m.t_ns, m.quat_wxyz, source="truth.csv")
    # 2e18 + 8e18 wraps to about -8.4e18 in int64 arithmetic
    with pytest.raises(ConfigError, match=r"truth.csv: a time offset of 8000000000000000000 ns moves"):
        run(stream, reference=ref, time_offset_ns=8 * 10**18)
    with pytest.raises(ConfigError, match="expected a value in the int64 range"):
        run(stream, reference=ref, time_offset_ns=2**63)
    with pytest.raises(ConfigError, match="expected an integer number of nanoseconds"):
        run(stream, reference=ref, time_offset_ns=0.5)  # type: ignore[arg-type]


def test_reference_nan_rows_are_counted_and_not_slerped_across(tmp_path: Path) -> None:
    m, stream = _sim(duration_s=4.0, rate_hz=200.0)
    # A 50 Hz reference file with a NaN hole of three rows in it.
    idx = np.arange(0, len(m), 4)
    lines = ["t_ns,qw,qx,qy,qz"]
    hole = {40, 41, 42}
    for j, i in enumerate(idx):
        q = m.quat_wxyz[i].tolist() if j not in hole else ["nan"] * 4
        lines.append(",".join([str(int(m.t_ns[i])), *map(str, q)]))
    path = tmp_path / "ref.csv"
    path.write_text("\n".join(lines) + "\n")
    ref = read_reference_file(path)
    assert ref.skipped_nonfinite == 3
    result = run(stream, runs=["quat/exp/cubic"], reference=ref)
    info = result.report.to_dict()["reference"]
    assert info["skipped_nonfinite"] == 3
    # gyro samples strictly between rows 39 and 43 of the reference: 4·4 − 1
    assert info["inside_gaps"] == 15
    assert info["outside_span"] == len(m) - 1 - idx[-1]
    err = result.runs[0].error_deg
    assert err is not None
    assert np.count_nonzero(np.isnan(err)) == 15 + info["outside_span"]
    # everywhere else the error is the one against the same rows without the hole
    full = OrientationSeries(m.t_ns[idx], m.quat_wxyz[idx], source="rows")
    err_full = run(stream, runs=["quat/exp/cubic"], reference=full).runs[0].error_deg
    assert err_full is not None
    ok = ~np.isnan(err)
    assert np.count_nonzero(np.isnan(err_full)) == info["outside_span"]
    np.testing.assert_allclose(err[ok], err_full[ok], rtol=1e-9, atol=1e-12)


def test_quaternion_order_named_in_the_header_gives_the_same_comparison(tmp_path: Path) -> None:
    m, stream = _sim(duration_s=4.0)
    path = tmp_path / "ref.csv"
    rows = [f"{int(t)},{q[1]!r},{q[3]!r},{q[0]!r},{q[2]!r}" for t, q in zip(m.t_ns, m.quat_wxyz.tolist(), strict=True)]
    path.write_text("\n".join(["t_ns,qx,qz,qw,qy", *rows]) + "\n")
    from_file = run(stream, runs=DEFAULT_RUNS, reference=read_reference_file(path))
    from_truth = run(stream, runs=DEFAULT_RUNS)
    for a, b in zip(from_file.runs, from_truth.runs, strict=True):
        assert a.error_deg is not None
        assert b.error_deg is not None
        np.testing.assert_allclose(a.error_deg, b.error_deg, rtol=1e-9, atol=1e-12)


def test_compare_takes_the_command_lines_words(tmp_path: Path) -> None:
    m, stream = _sim(duration_s=6.0, still_s=2.0, bias_rad_s=BIAS)
    path = tmp_path / "truth.csv"
    pairs = zip(m.t_ns, m.quat_wxyz.tolist(), strict=True)
    path.write_text(
        "\n".join(["t_ns,qw,qx,qy,qz", *(f"{int(t)},{q[0]!r},{q[1]!r},{q[2]!r},{q[3]!r}" for t, q in pairs)])
    )
    by_series = imuprop.compare(stream, reference=read_reference_file(path), bias="static", runs="quat,euler")
    for ref in (str(path), path):
        by_name = imuprop.compare(stream, reference=ref, bias="static", runs="quat,euler")
        assert by_name.reference is not None
        assert by_name.reference.source == str(path)
        assert [r.drift for r in by_name.runs] == [r.drift for r in by_series.runs]
    assert [r.label for r in by_series.runs] == ["quat/exp/cubic", "euler/rk4/cubic"]
    np.testing.assert_allclose(by_series.bias.rad_s, BIAS, atol=1e-12)  # the still start gives it exactly
    # without a reference: the initial orientation as text, a given bias as text, the policy by its fields
    m, moving = _sim(duration_s=6.0, bias_rad_s=BIAS)  # no still start: ω jumps where the motion starts
    bare = moving.replace(reference=None)
    report = imuprop.compare(
        bare, runs="quat", initial="30,0,0", bias="-0.0022,0.0207,0.0758", policy={"on_gap": "split"}
    )
    q_end = so3.quat_multiply(so3.euler_zyx_to_quat(np.radians([30.0, 0.0, 0.0])), m.quat_wxyz[-1])
    assert so3.geodesic_angle(np.array(report.runs[0].final_quat_wxyz), q_end) < 1e-6
    with pytest.raises(ConfigError, match="policy: unknown field"):
        imuprop.compare(bare, policy={"on_gaps": "split"})
    with pytest.raises(ConfigError, match="reference: expected an OrientationSeries, a file or a topic"):
        imuprop.compare(bare, reference=m.quat_wxyz)  # type: ignore[arg-type]  # the wrong type on purpose


def test_a_topic_of_the_streams_own_bag_is_a_reference(tmp_path: Path) -> None:
    from imuprop.simulate.bag import write_log

    m, stream = _sim("coning", duration_s=3.0)
    bag = write_log(tmp_path / "coning.bag", stream.replace(source=str(tmp_path / "coning.bag")))
    from_bag = imuprop.read(bag)
    report = imuprop.compare(from_bag, reference="/imu/data", runs="quat")
    assert report.reference is not None
    assert report.reference.source == f"{bag}:/imu/data"
    assert report.reference.samples == len(m)
    assert report.runs[0].drift is not None
    assert report.runs[0].drift.max_deg < 1e-5


def test_without_a_reference_runs_are_measured_against_the_most_accurate() -> None:
    _, stream = _sim("gimbal-pass", duration_s=10.0)
    stream = stream.replace(reference=None)
    result = run(stream, runs=[*DEFAULT_RUNS, RunSpec("quat", "exp", "cubic")])
    report = result.report.to_dict()
    assert report["reference"] is None
    assert report["drift_against"] == "run:quat/exp/cubic"
    assert "no reference" in report["drift_note"]
    yard = [r for r in report["runs"] if r.get("yardstick")]
    assert [f"{r['method']}/{r['solver']}/{r['omega']}" for r in yard] == ["quat/exp/cubic"]
    assert all(r["drift"]["against"] == "run:quat/exp/cubic" for r in report["runs"])
    # the Euler run's pass through pitch 90° is measured against the best non-Euler run
    euler = next(r for r in report["runs"] if r["method"] == "euler")
    locks = [e for e in euler["events"] if e["kind"] == "gimbal_lock"]
    assert len(locks) == 1
    assert locks[0]["data"]["against"] == "quat/exp/cubic"
    assert locks[0]["data"]["after_deg"] >= locks[0]["data"]["before_deg"]
    text = format_compare(result.report)
    assert "no reference: every run is compared against the most accurate one, quat/exp/cubic" in text
    assert "quat/exp/cubic *" in text


def test_table_is_aligned_and_a_large_uncorrected_drift_is_flagged() -> None:
    _, stream = _sim(duration_s=30.0, bias_rad_s=BIAS)
    report = run(stream, runs=DEFAULT_RUNS).report
    table = format_table(report).splitlines()
    assert len(table) == 1 + len(DEFAULT_RUNS)
    assert len({len(line) for line in table}) == 1  # right-aligned to one width
    for line, r in zip(table[1:], report.runs, strict=True):
        assert line.startswith(r.label)
        assert r.drift is not None
        assert f"{r.drift.final_deg:.3f}" in line
    text = format_compare(report)
    assert "WARNING" in text
    assert "with no bias correction" in text
    assert "bias='fit'" in text  # the library's spelling; the CLI prints --bias fit
    assert "--" not in text
    fitted = format_compare(run(stream, runs=DEFAULT_RUNS, bias="fit").report)
    assert "WARNING" not in fitted
    assert "bias: fitted to the reference" in fitted


@pytest.mark.parametrize(
    ("bias_rad_s", "duration_s", "warned"), [(0.004, 30.0, True), (0.004, 2.0, False), (0.0004, 30.0, False)]
)
def test_a_fast_drift_short_of_large_is_flagged_too(bias_rad_s: float, duration_s: float, warned: bool) -> None:
    # 0.004 rad/s is 13.8°/min: 6.9° after 30 s is short of LARGE_DRIFT_DEG but grows past 1°/min; after 2 s it
    # is 0.46°, under FAST_DRIFT_MIN_DEG; a tenth of the bias grows at 1.4°/min but ends 0.69° off.
    _, stream = _sim(duration_s=duration_s, bias_rad_s=(0.0, 0.0, bias_rad_s))
    report = run(stream, runs=DEFAULT_RUNS).report
    finals = [r.drift.final_deg for r in report.runs if r.drift is not None]
    assert max(finals) < LARGE_DRIFT_DEG
    text = format_compare(report)
    assert ("with no bias correction" in text) is warned


def test_the_compare_text_lists_the_streams_anomalies_but_not_the_runs_events() -> None:
    m, stream = _sim("gimbal-pass", duration_s=6.0)
    keep = np.r_[0:400, 460 : len(m)]  # 60 samples of 200 Hz missing: a 0.305 s gap after 1.995 s
    dup = np.r_[keep[:700], keep[699], keep[700:]]  # and sample 699 of those left, twice
    gappy = stream.replace(t_ns=stream.t_ns[dup], omega_b=stream.omega_b[dup])
    report = run(gappy, runs=["quat/exp/cubic", "euler/rk4/cubic"]).report
    assert any(e.kind == "gimbal_lock" for r in report.runs for e in r.events)
    text = format_compare(report).splitlines()
    start = text.index("data quality:")
    section = text[start + 1 : start + 5]
    duplicate = next(e for e in report.events if e.kind == "duplicate")
    assert duplicate.t0_ns == m.t_ns[keep[699]]
    assert section == [
        "  gap: 1 event(s), 0.305 s without samples (bridged)",
        "    +1.995 s: no sample for 0.305 s before sample 400: 61 × the median interval 5 ms",
        "  duplicate: 1 event(s) (dropped)",
        f"    +{(m.t_ns[keep[699]] - m.t_ns[0]) * 1e-9:.3f} s: {duplicate.detail}",
    ]
    assert not any("gimbal" in line for line in text[start:])  # the Euler run's events are in its table row
    clean = format_compare(run(stream, runs=["quat"]).report).splitlines()
    assert "data quality: no gaps, duplicates, backward steps, non-finite or saturated samples" in clean


# --- the EuRoC excerpt against its 200 Hz ground truth ------------------------------------------

EUROC = "euroc-v1_02"
Euroc = tuple[GyroStream, OrientationSeries, NDArray[np.float64]]


@pytest.fixture(scope="module")
def euroc(realdata: Path) -> Euroc:
    stream = imuprop.read(realdata / EUROC / "imu_excerpt/mav0/imu0/data.csv")
    gt_path = realdata / EUROC / "groundtruth/V102_groundtruth.csv"
    ref = load_reference(gt_path, log=stream)
    gt = np.loadtxt(gt_path, delimiter=",", comments="#")
    return stream, ref, gt[0, 11:14]  # the ground truth's own gyro bias b_w_RS_S at its start


@pytest.mark.realdata
def test_euroc_fitted_bias_stays_within_045_deg(euroc: Euroc) -> None:
    stream, ref, gt_bias = euroc
    result = run(stream, runs=DEFAULT_RUNS, reference=ref, bias="fit")
    quat = result.runs[0].result
    assert quat.method == "quat"
    assert quat.drift is not None
    assert quat.drift.duration_s == pytest.approx(39.0, abs=0.1)  # the ~39 s overlap
    assert quat.drift.max_deg <= 0.45
    # A constant bias cannot follow the real one's drift over 39 s: issue 5 measured ~0.42° for the best one.
    assert quat.drift.max_deg == pytest.approx(0.42, abs=0.01)
    # the fitted bias is close to the ground truth's own estimate
    np.testing.assert_allclose(result.report.bias.rad_s, gt_bias, atol=5e-4)


@pytest.mark.realdata
def test_euroc_ground_truth_bias_ends_within_half_a_degree(
    euroc: Euroc,
) -> None:
    stream, ref, gt_bias = euroc
    text = ",".join(repr(float(v)) for v in gt_bias)
    report = run(stream, runs=DEFAULT_RUNS, reference=ref, bias=text).report
    assert report.bias.mode == "given"
    for r in report.runs:
        assert r.drift is not None
        # README: ends 0.41° off after 39 s, stays within 0.61°
        assert r.drift.final_deg < 0.5
        assert r.drift.max_deg < 0.65


@pytest.mark.realdata
def test_euroc_without_bias_is_105_deg_off_and_says_so(
    euroc: Euroc,
) -> None:
    stream, ref, _ = euroc
    report = run(stream, runs=DEFAULT_RUNS, reference=ref, bias="none").report
    for r in report.runs:
        assert r.drift is not None
        assert 100.0 <= r.drift.final_deg <= 110.0  # README: "off by ~105° after 39 s"
        assert r.drift.duration_s == pytest.approx(39.0, abs=0.1)
    text = format_compare(report)
    warning = [line for line in text.splitlines() if line.startswith("WARNING")]
    assert len(warning) == 2
    # the warning names a run that ends farthest off (to the 4 digits shown), with the report's own figures
    finals = {r.label: r.drift.final_deg for r in report.runs if r.drift is not None}
    farthest = max(finals.values())
    expected = {
        f"WARNING: {r.label} ends {r.drift.final_deg:.1f}° off reference after {r.drift.duration_s:.1f} s "
        f"({r.drift.rate_deg_per_min:.1f}°/min) with no bias correction."
        for r in report.runs
        if r.drift is not None and f"{r.drift.final_deg:.4g}" == f"{farthest:.4g}"
    }
    assert warning[0] in expected
    assert "bias='fit'" in warning[1]


@pytest.mark.realdata
def test_euroc_through_a_tum_reference_gives_the_same_numbers(tmp_path: Path, realdata: Path, euroc: Euroc) -> None:
    stream, ref, _ = euroc
    # TUM from the ground truth's own text: t in seconds, position, then qx qy qz qw.
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for row in (realdata / EUROC / "groundtruth/V102_groundtruth.csv").read_text().splitlines()[1:]:
        c = [v.strip() for v in row.split(",")]
        t = int(c[0])
        lines.append(f"{t // SEC}.{t % SEC:09d} {c[1]} {c[2]} {c[3]} {c[5]} {c[6]} {c[7]} {c[4]}")
    tum = tmp_path / "V102.tum"
    tum.write_text("\n".join(lines) + "\n")
    tum_ref = load_reference(tum, log=stream)
    np.testing.assert_array_equal(tum_ref.t_ns, ref.t_ns)
    np.testing.assert_array_equal(tum_ref.quat_wxyz, ref.quat_wxyz)
    for bias in ("fit", "none"):
        a = run(stream, runs=DEFAULT_RUNS, reference=ref, bias=bias).report.to_dict()
        b = run(stream, runs=DEFAULT_RUNS, reference=tum_ref, bias=bias).report.to_dict()
        assert [r["drift"] for r in a["runs"]] == [{**r["drift"]} for r in b["runs"]]
        assert a["bias"]["rad_s"] == b["bias"]["rad_s"]


def _gimbal_pass_report() -> tuple[imuprop.model.Report, float]:
    # As sample_data/gimbal_pass.csv: pitch crosses 90° halfway between two samples at 60°/s.
    _, stream = _sim("gimbal-pass", duration_s=5.0, rate_hz=100.0, pitch_rate_deg_s=60, cross_s=2.505)
    report = run(stream, runs=parse_runs("quat,euler")).report
    euler = report.runs[1]
    (lock,) = [e for e in euler.events if e.kind == "gimbal_lock"]
    return report, lock.data["jump_deg"]


def test_a_drift_from_gimbal_lock_is_blamed_on_it_and_not_on_a_bias() -> None:
    report, jump = _gimbal_pass_report()
    euler = report.runs[1]
    assert euler.drift is not None
    assert euler.drift.final_deg > 3.0  # README: "departs from the truth by 3.3°"
    assert jump >= 0.5 * euler.drift.final_deg
    warnings = [line for line in format_compare(report).splitlines() if line.startswith("WARNING")]
    assert warnings == [
        f"WARNING: {euler.label} ends {euler.drift.final_deg:.1f}° off reference after {euler.drift.duration_s:.1f} s "
        f"({euler.drift.rate_deg_per_min:.1f}°/min): its passes through gimbal lock account for {jump:+.1f}° of it. "
        "Euler angles lose an axis there, which no bias correction mends: method='quat' or method='matrix' has no "
        "such singularity."
    ]


def test_an_euler_run_alone_through_gimbal_lock_is_not_blamed_on_a_bias() -> None:
    # No other method ran, so the pass's cost is unmeasured: a warning without a cause, not "a constant bias".
    _, stream = _sim("gimbal-pass", duration_s=5.0, rate_hz=100.0, pitch_rate_deg_s=60, cross_s=2.505)
    report = run(stream, runs=parse_runs("euler")).report
    (euler,) = report.runs
    assert euler.drift is not None
    assert euler.drift.final_deg > 3.0
    warnings = [line for line in format_compare(report).splitlines() if line.startswith("WARNING")]
    assert warnings == [
        f"WARNING: {euler.label} ends {euler.drift.final_deg:.1f}° off reference after {euler.drift.duration_s:.1f} s "
        f"({euler.drift.rate_deg_per_min:.1f}°/min); it passed through gimbal lock, where Euler angles lose an axis, "
        "which may account for it: compare runs='quat,euler' measures what each pass cost."
    ]


def test_past_a_gimbal_lock_the_next_run_off_is_looked_at() -> None:
    from dataclasses import replace

    report, jump = _gimbal_pass_report()
    quat, euler = report.runs
    assert quat.drift is not None
    assert euler.drift is not None
    # The quaternion run made to end 3° off at 36°/min (as with a bias), less than the Euler run: warned about
    # after the Euler run's gimbal lock.
    drifting = replace(quat, drift=replace(quat.drift, final_deg=3.0, rate_deg_per_min=36.0))
    warnings = [ln for ln in format_compare(replace(report, runs=(drifting, euler))).splitlines() if "WARNING" in ln]
    assert len(warnings) == 3
    assert warnings[0].startswith(f"WARNING: {euler.label} ends")
    assert "gimbal lock" in warnings[0]
    assert warnings[1].startswith(f"WARNING: {quat.label} ends 3.0° off")
    assert "no bias correction" in warnings[1]
    assert "bias='fit'" in warnings[2]
    # An Euler run whose gimbal lock is less than half its error is warned about for the rest: with the
    # quaternion run beside it on the truth, the Euler formulation's, not a bias.
    far = replace(euler, drift=replace(euler.drift, final_deg=2.5 * jump))
    warnings = [ln for ln in format_compare(replace(report, runs=(quat, far))).splitlines() if "WARNING" in ln]
    assert len(warnings) == 1
    assert warnings[0].startswith(f"WARNING: {euler.label} ends")
    assert "the Euler-angle ODE alone departs" in warnings[0]
    # With the quaternion run off too, a bias is the likelier cause of both.
    warnings = [ln for ln in format_compare(replace(report, runs=(drifting, far))).splitlines() if "WARNING" in ln]
    assert len(warnings) == 2
    assert warnings[0].startswith(f"WARNING: {euler.label} ends")
    assert "no bias correction" in warnings[0]


def test_an_euler_run_off_beside_a_quaternion_run_on_the_truth_is_the_formulations_doing() -> None:
    from dataclasses import replace

    report, _ = _gimbal_pass_report()
    quat, euler = report.runs
    assert quat.drift is not None
    assert euler.drift is not None
    assert quat.drift.max_deg < 1e-5
    # Its passes through gimbal lock left out (as a pass just outside the margin raises none): no bias, no
    # gap and no lock explains an Euler run that departs where the quaternion run on the same rates does not.
    unlocked = replace(euler, events=tuple(e for e in euler.events if e.kind != "gimbal_lock"))
    warnings = [ln for ln in format_compare(replace(report, runs=(quat, unlocked))).splitlines() if "WARN" in ln]
    assert warnings == [
        f"WARNING: {euler.label} ends {euler.drift.final_deg:.1f}° off reference after {euler.drift.duration_s:.1f} s "
        f"({euler.drift.rate_deg_per_min:.1f}°/min), where {quat.label} stays within {quat.drift.max_deg:.3g}°: the "
        "Euler-angle ODE alone departs. Its rates grow as 1/cos(pitch) near ±90° pitch, so a pass close to gimbal "
        "lock, though outside the gimbal margin, costs its steps their accuracy, the more so the coarser the "
        "sampling: a wider margin (gimbal_margin_deg=15) marks such passes and measures what each cost; "
        "method='quat' or method='matrix' has no such singularity."
    ]


@pytest.mark.realdata
def test_the_euler_run_of_a_fast_real_log_is_blamed_on_its_formulation_and_a_wider_margin_measures_it(
    realdata: Path,
) -> None:
    # sparkfun_razor.bag: |ω| up to the sensor's full scale, ~40 rad/s, at 69 Hz (README): 30° between samples.
    stream = imuprop.read(realdata / "ros1-imu_tools" / "sparkfun_razor.bag")
    report = run(stream, runs=DEFAULT_RUNS).report
    quat, matrix, euler = report.runs
    assert quat.yardstick
    assert matrix.drift is not None
    assert euler.drift is not None
    assert matrix.drift.max_deg < 1e-9  # the two exponential runs of the same ω model agree
    assert euler.drift.final_deg > 10.0
    assert not [e for e in euler.events if e.kind == "gimbal_lock"]  # within 5° of the lock nowhere
    warnings = [ln for ln in format_compare(report).splitlines() if "WARN" in ln]
    assert len(warnings) == 1
    assert warnings[0].startswith(f"WARNING: {euler.label} ends {euler.drift.final_deg:.1f}° off run:{quat.label}")
    assert f"where {matrix.label} stays within" in warnings[0]
    # The margin it suggests finds the pass, and the pass accounts for most of the departure.
    wider = run(stream, runs=DEFAULT_RUNS, gimbal_margin_deg=15.0).report
    jumps = [e.data["jump_deg"] for e in wider.runs[2].events if e.kind == "gimbal_lock"]
    assert jumps
    assert abs(sum(jumps)) > 0.5 * euler.drift.final_deg
    assert "its passes through gimbal lock account for" in format_compare(wider)


@pytest.mark.realdata
def test_an_auto_offset_on_a_log_with_gaps_in_its_own_reference_is_estimated(realdata: Path) -> None:
    # ardrone_imu.bag: gaps up to 1.0 s in the one stream of messages that holds both the rates and the onboard
    # estimate (README). The fit once started, or tried an offset, with a gap on its first sample: a NaN start.
    stream = imuprop.read(realdata / "ros2-imu_tools" / "ardrone_imu_sqlite3")
    assert stream.reference is not None
    report = run(stream, runs=parse_runs("quat"), reference=stream.reference, time_offset_ns="auto").report
    assert report.reference is not None
    assert report.reference.time_offset is not None
    assert report.reference.time_offset.refined
    assert abs(report.reference.time_offset_ns) < 0.5e9  # within the search's ±0.5 s


def test_methods_that_disagree_without_a_reference_are_blamed_on_their_models_at_large_steps() -> None:
    # Coning at 12 rad/s sampled at 20 Hz (0.6 rad between samples): zero-order hold drifts from the cubic
    # model on the same rates; neither a bias nor the rates' frame parts two runs of one stream.
    m = simulate.motion("coning", rate_hz=20.0, duration_s=60.0, coning_rate_rad_s=12.0, half_angle_deg=20)
    report = run(simulate.to_stream(m).replace(reference=None), runs=parse_runs("quat,quat/exp/zoh,matrix")).report
    cubic, zoh, matrix = report.runs
    assert cubic.yardstick
    assert zoh.drift is not None
    assert matrix.drift is not None
    assert matrix.drift.max_deg < 1e-9
    assert zoh.drift.final_deg > LARGE_DRIFT_DEG
    warnings = [ln for ln in format_compare(report).splitlines() if "WARN" in ln]
    assert warnings == [
        f"WARNING: {zoh.label} ends {zoh.drift.final_deg:.1f}° off run:{cubic.label} after "
        f"{zoh.drift.duration_s:.1f} s ({zoh.drift.rate_deg_per_min:.1f}°/min): the methods disagree, as their ω "
        "models and solvers do where the rotation between samples is large (omega='cubic' with solver='exp' "
        "follows it best); if the rates cannot be that fast, check their unit"
    ]


def test_the_yardstick_measured_against_itself_is_exactly_zero() -> None:
    # Not the rounding of its error rotation's sums (3e-15° and the like, shown in its row before).
    m = simulate.motion("euler-sine", rate_hz=200.0, duration_s=10.0)
    report = run(simulate.to_stream(m).replace(reference=None), runs=DEFAULT_RUNS).report
    (stick,) = [r for r in report.runs if r.yardstick]
    assert stick.drift is not None
    figures = (stick.drift.final_deg, stick.drift.max_deg, stick.drift.rms_deg, stick.drift.rate_deg_per_min)
    assert figures == (0.0, 0.0, 0.0, 0.0)
    others = [r.drift.max_deg for r in report.runs if not r.yardstick and r.drift is not None]
    assert all(d > 0 for d in others)
