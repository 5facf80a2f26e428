"""Explaining drift: clock offset, frame rotation and calibration models recovered from simulated logs
whose truth is known in closed form, and from EuRoC V1_02 against its ground truth."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from imuprop import simulate, so3
from imuprop.cli import cli
from imuprop.envelope import noise_model
from imuprop.model import OrientationSeries, Report
from imuprop.pipeline import run
from imuprop.readers import read
from imuprop.reference import read_reference_file
from imuprop.simulate.logs import write_log
from imuprop.textreport import format_summary

BIAS = (0.01, -0.02, 0.005)  # rad/s


def _sim(duration_s: float = 30.0, **params: Any) -> Any:
    m = simulate.motion("euler-sine", rate_hz=200.0, duration_s=duration_s, bias_rad_s=BIAS, seed=3, **params)
    return m, simulate.to_stream(m)


def _rotation_error_deg(q_a: Any, q_b: Any) -> float:
    return float(np.degrees(so3.geodesic_angle(np.asarray(q_a), np.asarray(q_b))))


# --- the simulated errors have the truth they claim ---------------------------------------------


def test_simulated_reference_is_offset_and_rotated_as_stated() -> None:
    offset, rpy = 0.04, (10.0, -20.0, 35.0)  # a whole number of 5 ms intervals: the rows fall on samples
    m, _ = _sim(5.0, time_offset_s=offset, frame_rpy_deg=rpy)
    later, _ = _sim(5.0 + offset, t0_ns=0)
    k = np.searchsorted(later.t_ns, m.t_ns + round(offset * 1e9))
    q_bs = so3.euler_zyx_to_quat(np.radians(rpy))
    # The row stamped t holds q_is(t + offset) ⊗ q_bs⁻¹.
    expected = so3.quat_multiply(later.quat_wxyz[k[:100]], so3.quat_conjugate(q_bs))
    assert m.reference_wxyz is not None
    np.testing.assert_allclose(so3.geodesic_angle(m.reference_wxyz[:100], expected), 0.0, atol=1e-12)


def test_simulated_scale_misalignment_and_drift_enter_the_rates_as_stated() -> None:
    plain, _ = _sim(5.0)
    m, _ = _sim(5.0, scale=(1.01, 0.99, 1.002), misalignment=(0.003, -0.002, 0.001), bias_rate_rad_s2=(1e-4, 0, 0))
    mat = simulate.sensor_matrix((1.01, 0.99, 1.002), (0.003, -0.002, 0.001))
    t = (m.t_ns - m.t_ns[0]) * 1e-9
    true_rate = plain.omega_b - np.array(BIAS)
    drift = np.array(BIAS) + t[:, None] * np.array([1e-4, 0.0, 0.0])
    np.testing.assert_allclose(m.omega_b, true_rate @ mat.T + drift, atol=1e-12)
    assert m.bias_true_rad_s is not None
    np.testing.assert_allclose(m.bias_true_rad_s, drift, atol=1e-15)


# --- time offset ----------------------------------------------------------------------------------


@pytest.mark.parametrize("offset_s", [0.0375, -0.12])
def test_time_offset_auto_recovers_a_known_offset_within_half_a_millisecond(offset_s: float) -> None:
    _, stream = _sim(noise_rad_s=1e-3, time_offset_s=offset_s)
    report = run(stream, bias="fit", time_offset_ns="auto").report
    assert report.reference is not None
    assert report.reference.time_offset is not None
    found = report.reference.time_offset
    assert found.refined
    assert found.note is None
    assert abs(report.reference.time_offset_ns - offset_s * 1e9) < 0.5e6
    assert abs(found.coarse_ns - offset_s * 1e9) < 5e6  # the cross-correlation alone: within one gyro interval
    assert found.correlation > 0.9
    assert found.standard_error_ns is not None
    np.testing.assert_allclose(report.bias.rad_s, BIAS, atol=2e-4)
    run0 = report.runs[0].drift
    assert run0 is not None
    assert run0.max_deg < 0.1


def test_a_search_bound_far_past_the_logs_finds_the_same_offset() -> None:
    _, stream = _sim(10.0, time_offset_s=0.0375)
    near, far = (run(stream, time_offset_ns="auto", max_time_offset_ns=ns).report for ns in (500_000_000, 2**62))
    assert near.reference is not None
    assert far.reference is not None  # lags that leave no overlap are not tried: once 2**62 ns of them, out of memory
    assert far.reference.time_offset_ns == near.reference.time_offset_ns
    assert near.reference.time_offset is not None
    assert far.reference.time_offset is not None
    assert (far.reference.time_offset.coarse_ns, far.reference.time_offset.note) == (
        near.reference.time_offset.coarse_ns,
        near.reference.time_offset.note,
    )
    assert far.reference.time_offset.max_ns == 2**62


def test_time_offset_auto_on_a_still_log_warns_and_keeps_the_coarse_value() -> None:
    m = simulate.motion("still", duration_s=20.0, noise_rad_s=1e-3, bias_rad_s=BIAS)
    report = run(simulate.to_stream(m), bias="static", time_offset_ns="auto").report
    assert report.reference is not None
    assert report.reference.time_offset is not None
    assert not report.reference.time_offset.refined
    assert "too little rotation" in (report.reference.time_offset.note or "")
    assert report.reference.time_offset_ns == report.reference.time_offset.coarse_ns


def test_time_offset_auto_without_bias_fit_refines_the_offset_with_the_given_bias() -> None:
    _, stream = _sim(time_offset_s=0.021)
    report = run(stream, bias=",".join(map(str, BIAS)), time_offset_ns="auto").report
    assert report.reference is not None
    assert abs(report.reference.time_offset_ns - 21e6) < 0.5e6
    assert report.bias.mode == "given"
    assert report.calibration is None
    assert "refined with the bias held)" in format_summary(report)
    assert "refined with no bias)" in format_summary(run(stream, time_offset_ns="auto").report)


def test_a_fit_starts_past_a_gap_of_the_reference_and_refuses_offsets_that_move_one_onto_its_start() -> None:
    # Once "initial: expected a finite … quaternion, found [nan, …]": the fit started from the reference in its gap.
    # A gap in the gyro and in the reference alike (one stream of messages carries both, as ardrone_imu.bag's),
    # from 50 ms in: past the fit's 50 ms margin at the reference's start, where the fit starts.
    _, whole = _sim(30.0, time_offset_s=0.02)
    assert whole.reference is not None
    t = whole.t_ns - whole.t_ns[0]
    keep = np.flatnonzero((t <= 50_000_000) | (t >= 550_000_000))
    stream = dataclasses.replace(whole, t_ns=whole.t_ns[keep], omega_b=whole.omega_b[keep], reference=None)
    ref = OrientationSeries(whole.reference.t_ns[keep], whole.reference.quat_wxyz[keep], source="ref")
    report = run(stream, reference=ref, bias="fit", time_offset_ns="auto").report
    assert report.reference is not None
    assert abs(report.reference.time_offset_ns - 20e6) < 0.5e6
    assert "refined with the bias fit)" in format_summary(report)
    # With the bias left in (this one pulls the offset up), the fit tries offsets that move the gap onto its
    # first sample: each scores as far off as can be and is stepped back from.
    m = simulate.motion("euler-sine", rate_hz=200.0, duration_s=30.0, bias_rad_s=(-0.05, 0, 0), time_offset_s=0.02)
    whole = simulate.to_stream(m)
    stream = dataclasses.replace(whole, t_ns=whole.t_ns[keep], omega_b=whole.omega_b[keep], reference=None)
    report = run(stream, reference=ref, bias="none", time_offset_ns="auto").report
    assert report.reference is not None
    assert report.reference.time_offset is not None
    assert report.reference.time_offset.refined
    assert "refined with no bias)" in format_summary(report)


# --- frame rotation -------------------------------------------------------------------------------


def test_frame_rotation_auto_recovers_the_rotation_within_005_degrees() -> None:
    rpy = (10.0, -20.0, 35.0)
    _, stream = _sim(noise_rad_s=1e-3, frame_rpy_deg=rpy)
    report = run(stream, bias="fit", frame_rotation="auto").report
    assert report.reference is not None
    assert report.reference.frame_rotation is not None
    frame = report.reference.frame_rotation
    truth = so3.euler_zyx_to_quat(np.radians(rpy))
    assert _rotation_error_deg(frame.quat_wxyz, truth) < 0.05
    np.testing.assert_allclose(frame.rpy_deg, rpy, atol=0.05)
    assert frame.rate_fit_rpy_deg is not None
    assert frame.rate_pairs
    assert _rotation_error_deg(so3.euler_zyx_to_quat(np.radians(frame.rate_fit_rpy_deg)), truth) < 1.0
    run0 = report.runs[0].drift
    assert run0 is not None
    assert run0.max_deg < 0.1


def test_a_given_frame_rotation_is_applied_before_the_comparison() -> None:
    _, stream = _sim(10.0, frame_rpy_deg=(0.0, 0.0, 90.0))
    plain = run(stream, bias="fit").report.runs[0].drift
    rotated = run(stream, bias="fit", frame_rotation="0,0,90").report
    assert plain is not None
    assert plain.max_deg > 10
    drift = rotated.runs[0].drift
    assert drift is not None
    assert drift.max_deg < 1e-3
    assert rotated.reference is not None
    assert rotated.reference.frame_rotation is not None
    assert rotated.reference.frame_rotation.mode == "given"


# --- calibration models -----------------------------------------------------------------------------


def _params(report: Report) -> dict[str, float]:
    assert report.calibration is not None
    return {p.name: p.value for p in report.calibration.parameters}


@pytest.mark.parametrize("suffix", [".bag", ".mcap"])
def test_a_calibration_fit_of_a_bag_keeps_its_other_clock_with_its_samples(tmp_path: Path, suffix: str) -> None:
    # A bag's stream carries the record time beside the header stamps: the fit, which starts after the
    # reference's first sample, once cut the stamps but not that clock, and refused every bag and MCAP log.
    scale = (1.01, 0.995, 1.003)
    m, _ = _sim(10.0, scale=scale)
    log = write_log(str(tmp_path / f"log{suffix}"), simulate.to_stream(m, source=str(tmp_path / f"log{suffix}")))
    stream = read(log)
    assert stream.alt_t_ns is not None
    report = run(stream, bias="fit", fit="bias+scale").report
    p = _params(report)
    np.testing.assert_allclose([p["scale_x"], p["scale_y"], p["scale_z"]], scale, atol=1e-6)
    np.testing.assert_allclose([p["bias_x@0"], p["bias_y@0"], p["bias_z@0"]], BIAS, atol=1e-6)


def test_bias_scale_recovers_per_axis_scale_factors_within_1e3() -> None:
    scale = (1.01, 0.995, 1.003)
    _, stream = _sim(noise_rad_s=1e-3, scale=scale)
    # 1e-3 rad/s per sample at 200 Hz is white rate noise of density 1e-3/√200 rad/√s.
    noise = noise_model(arw=1e-3 / np.sqrt(200.0))
    report = run(stream, bias="fit", fit="bias+scale", noise=noise).report
    assert report.envelope is not None
    assert report.envelope.verdict != "outside 3σ"  # the error left is what the noise explains
    p = _params(report)
    np.testing.assert_allclose([p["scale_x"], p["scale_y"], p["scale_z"]], scale, atol=1e-3)
    np.testing.assert_allclose([p["bias_x@0"], p["bias_y@0"], p["bias_z@0"]], BIAS, atol=2e-4)
    assert report.calibration is not None
    assert all(q.standard_error > 0 for q in report.calibration.parameters)
    assert report.calibration.best_out_of_sample in ("bias+scale", "full")
    drift = report.runs[0].drift
    assert drift is not None
    assert drift.max_deg < 0.1


def test_full_recovers_misalignment_with_a_rotated_reference() -> None:
    scale, mis = (1.01, 0.995, 1.003), (0.002, -0.001, 0.003)
    _, stream = _sim(noise_rad_s=1e-3, scale=scale, misalignment=mis, frame_rpy_deg=(10.0, -20.0, 35.0))
    report = run(stream, bias="fit", fit="full", frame_rotation="auto").report
    p = _params(report)
    truth = simulate.sensor_matrix(scale, mis)
    for (r, c), v in np.ndenumerate(truth):
        name = f"M_{'xyz'[r]}{'xyz'[c]}"
        if c >= r:
            assert abs(p[name] - v) < 1e-3, name
    assert report.reference is not None
    assert report.reference.frame_rotation is not None
    truth_q = so3.euler_zyx_to_quat(np.radians((10.0, -20.0, 35.0)))
    assert _rotation_error_deg(report.reference.frame_rotation.quat_wxyz, truth_q) < 0.05
    drift = report.runs[0].drift
    assert drift is not None
    assert drift.max_deg < 0.1


def test_bias_drift_follows_a_linear_bias_and_predicts_out_of_sample() -> None:
    slope = (2e-4, -1e-4, 3e-4)  # rad/s²: the bias moves by 0.006 rad/s over 30 s
    m, stream = _sim(noise_rad_s=1e-3, bias_rate_rad_s2=slope)
    constant = run(stream, bias="fit").report
    drifting = run(stream, bias="fit", bias_drift_s=15.0).report
    d_const, d_drift = constant.runs[0].drift, drifting.runs[0].drift
    assert d_const is not None
    assert d_drift is not None
    assert d_drift.max_deg < 0.1 < d_const.max_deg
    assert drifting.calibration is not None
    assert drifting.calibration.knots == 3
    assert drifting.calibration.best_out_of_sample == "bias, drift 15 s"
    p = _params(drifting)
    assert m.bias_true_rad_s is not None
    np.testing.assert_allclose([p["bias_x@0"], p["bias_y@0"], p["bias_z@0"]], m.bias_true_rad_s[0], atol=5e-4)


def test_knots_closer_than_the_reference_spacing_score_worse_out_of_sample() -> None:
    m = simulate.motion("euler-sine", rate_hz=100.0, duration_s=20.0, bias_rad_s=BIAS, noise_rad_s=2e-3, seed=5)
    stream = simulate.to_stream(m)
    sparse = OrientationSeries(m.t_ns[::10], m.quat_wxyz[::10], source="sparse")  # 10 Hz reference
    report = run(stream, reference=sparse, bias="fit", bias_drift_s=0.05).report
    assert report.calibration is not None
    scores = {s.model: s for s in report.calibration.scores}
    overfit, plain = scores["bias, drift 0.05 s"], scores["bias"]
    assert overfit.in_sample_rms_deg < plain.in_sample_rms_deg
    assert overfit.out_of_sample_rms_deg > 2 * plain.out_of_sample_rms_deg
    assert report.calibration.best_out_of_sample != "bias, drift 0.05 s"
    summary = format_summary(report)
    assert "the model that explains the drift best out of sample: bias" in summary
    assert "bias, drift 0.05 s fits the first part better" in summary
    assert "memorises rather than explains" in summary


# --- the command line -------------------------------------------------------------------------------


def test_compare_cli_reports_and_summarises_every_estimate(tmp_path: Path) -> None:
    path = tmp_path / "sine.csv"
    m = simulate.motion(
        "euler-sine", duration_s=20.0, bias_rad_s=BIAS, time_offset_s=0.0375, frame_rpy_deg=(5, -3, 20), seed=1
    )
    write_log(path, simulate.to_stream(m, source=str(path)))
    out = tmp_path / "report.json"
    args = ["compare", str(path), "--reference", str(path), "--bias", "fit", "--time-offset", "auto"]
    args += ["--frame-rotation", "auto", "--fit", "bias+scale", "--arw", "1e-4", "--report", str(out)]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    assert abs(data["reference"]["time_offset_ns"] - 37.5e6) < 0.5e6
    assert set(data["reference"]["time_offset"]) >= {"coarse_ns", "correlation", "motion_rad_s", "standard_error_ns"}
    assert set(data["reference"]["frame_rotation"]) >= {"rpy_deg", "quat_wxyz", "standard_error_deg"}
    assert data["calibration"]["fit"] == "bias+scale"
    assert data["calibration"]["scores"]
    assert data["envelope"]["verdict"] in ("inside 1σ", "inside 3σ")
    for phrase in ("time offset: 37.5", "frame rotation", "best out of sample", "noise envelope"):
        assert phrase in res.output, phrase


@pytest.mark.parametrize(
    "asked",
    [["--bias", "fit", "--fit", "bias+scale"], ["--time-offset", "auto"], ["--frame-rotation", "auto"],
     ["--bias", "fit", "--bias-drift", "5"]],
)  # fmt: skip
def test_a_calibration_fit_of_delta_angles_is_one_line(tmp_path: Path, asked: list[str]) -> None:
    # Once a ValueError traceback: the refusal was raised as about 'fit' without starting with it.
    path = tmp_path / "increments.csv"
    m = simulate.motion("euler-sine", duration_s=5.0, bias_rad_s=BIAS)
    write_log(str(path), simulate.to_stream(m, source=str(path), increments=True))
    res = CliRunner().invoke(cli, ["compare", str(path), *asked], catch_exceptions=False)
    assert res.exit_code == 1
    assert res.stderr == (
        f"Error: {path}: the calibration fit (--fit bias+scale, --fit full, --bias-drift S, --time-offset auto, "
        "--frame-rotation auto) models gyro rates; expected rates, found delta angles\n"
    )
    # A constant bias fitted alone is no such fit: the increments are integrated with it subtracted.
    res = CliRunner().invoke(cli, ["compare", str(path), "--bias", "fit"], catch_exceptions=False)
    assert res.exit_code == 0, res.stderr


def test_fit_without_bias_fit_is_one_line_naming_the_flag(tmp_path: Path) -> None:
    path = tmp_path / "sine.csv"
    write_log(path, simulate.to_stream(simulate.motion("euler-sine", duration_s=3.0), source=str(path)))
    res = CliRunner().invoke(cli, ["compare", str(path), "--reference", str(path), "--fit", "full"])
    assert res.exit_code == 1
    assert res.output.count("\n") == 1
    assert "--fit" in res.output
    assert "--bias fit" in res.output


# --- real data: EuRoC V1_02 ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def euroc(realdata: Path) -> tuple[Any, OrientationSeries]:
    root = realdata / "euroc-v1_02"
    stream = read(root / "imu_excerpt" / "mav0" / "imu0" / "data.csv")
    return stream, read_reference_file(root / "groundtruth" / "V102_groundtruth.csv")


@pytest.mark.realdata
def test_euroc_ground_truth_is_on_the_imu_clock_within_2_ms(euroc: tuple[Any, OrientationSeries]) -> None:
    stream, gt = euroc
    report = run(stream, reference=gt, bias="fit", time_offset_ns="auto").report
    assert report.reference is not None
    assert report.reference.time_offset is not None
    assert report.reference.time_offset.refined
    assert abs(report.reference.time_offset_ns) < 2e6
    # The ground truth's own bias estimate (README): the joint fit lands beside it.
    np.testing.assert_allclose(report.bias.rad_s, (-0.0022, 0.0207, 0.0758), atol=1e-3)


@pytest.mark.realdata
def test_euroc_ground_truth_shifted_by_a_known_amount_is_recovered(euroc: tuple[Any, OrientationSeries]) -> None:
    stream, gt = euroc
    base = run(stream, reference=gt, bias="fit", time_offset_ns="auto").report.reference
    shift_ns = 80_000_000  # the ground truth stamped 80 ms late: it needs -80 ms
    late = dataclasses.replace(gt, t_ns=gt.t_ns + shift_ns)
    report = run(stream, reference=late, bias="fit", time_offset_ns="auto").report
    assert base is not None
    assert report.reference is not None
    assert abs(report.reference.time_offset_ns - (base.time_offset_ns - shift_ns)) < 1e6
    assert abs(report.reference.time_offset_ns + shift_ns) < 2e6


@pytest.mark.realdata
def test_euroc_ground_truth_in_a_rotated_frame_is_rotated_back(euroc: tuple[Any, OrientationSeries]) -> None:
    stream, gt = euroc
    own = run(stream, reference=gt, bias="fit", frame_rotation="auto").report.reference
    assert own is not None
    assert own.frame_rotation is not None
    # The ground truth's body frame is the IMU's to within a fraction of a degree.
    assert _rotation_error_deg(own.frame_rotation.quat_wxyz, [1.0, 0.0, 0.0, 0.0]) < 0.5
    q_bs = so3.euler_zyx_to_quat(np.radians((3.0, -8.0, 120.0)))
    rotated = dataclasses.replace(gt, quat_wxyz=so3.quat_multiply(gt.quat_wxyz, so3.quat_conjugate(q_bs)))
    report = run(stream, reference=rotated, bias="fit", frame_rotation="auto").report
    assert report.reference is not None
    assert report.reference.frame_rotation is not None
    expected = so3.quat_multiply(q_bs, np.asarray(own.frame_rotation.quat_wxyz))
    assert _rotation_error_deg(report.reference.frame_rotation.quat_wxyz, expected) < 0.05
    drift = report.runs[0].drift
    assert drift is not None
    assert drift.max_deg < 0.5


def test_integrate_prints_the_estimated_offset(tmp_path: Path) -> None:
    path = tmp_path / "sine.csv"
    m = simulate.motion("euler-sine", duration_s=10.0, bias_rad_s=BIAS, time_offset_s=-0.05, seed=1)
    write_log(path, simulate.to_stream(m, source=str(path)))
    args = ["integrate", str(path), "-o", str(tmp_path / "out.csv"), "--bias", "fit", "--time-offset", "auto"]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "time offset: -50" in res.output


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--bias-drift", "5"], "--bias-drift 5: expected together with --bias fit"),
        (["--time-offset", "auto", "--align", "none"], "--time-offset auto: expected a reference"),
        (["--frame-rotation", "1,2,3"], "--frame-rotation: expected a reference"),
        (["--frame-rotation", "sideways"], "--frame-rotation sideways: expected auto or ROLL,PITCH,YAW"),
    ],
)
def test_explain_options_errors_name_their_flags(tmp_path: Path, args: list[str], flag: str) -> None:
    path = tmp_path / "still.csv"
    m = simulate.motion("euler-sine", duration_s=3.0)
    write_log(path, simulate.to_stream(m, source=str(path)).replace(reference=None))
    res = CliRunner().invoke(cli, ["compare", str(path), *args])
    assert res.exit_code == 1, res.output
    assert flag in res.output
    assert res.output.count("\n") == 1


@pytest.mark.parametrize(
    ("drift", "expected"),
    [
        ("5e-324", "--bias-drift 4.94066e-324: expected knots a nanosecond apart or more"),  # a ZeroDivisionError
        ("1e-6", "--bias-drift 1e-06: 2900001 knots over 2.9 s is beyond 2e+07 Jacobian entries"),  # counted first
    ],
)
def test_bias_knots_closer_than_can_be_fitted_are_refused_before_any_is_made(
    tmp_path: Path, drift: str, expected: str
) -> None:
    path = tmp_path / "sine.csv"
    write_log(path, simulate.to_stream(simulate.motion("euler-sine", duration_s=3.0), source=str(path)))
    res = CliRunner().invoke(cli, ["compare", str(path), "--bias", "fit", "--bias-drift", drift])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(f"Error: {expected}")
    assert res.stderr.count("\n") == 1


def test_time_offset_auto_with_a_reference_over_part_of_the_log() -> None:
    m, stream = _sim(40.0, time_offset_s=0.03)
    assert m.reference_wxyz is not None
    part = slice(2000, 4000)  # 10 s of the 40 s
    ref = OrientationSeries(m.t_ns[part], m.reference_wxyz[part], source="part")
    report = run(stream, reference=ref, bias="fit", time_offset_ns="auto").report
    assert report.reference is not None
    assert abs(report.reference.time_offset_ns - 30e6) < 0.5e6
