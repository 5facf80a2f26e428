"""Rotation increments (delta angles): integrated directly, with and without the coning correction."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import imuprop
from imuprop import simulate as sim
from imuprop import so3
from imuprop.cli import cli
from imuprop.errors import ConfigError, UnitsError
from imuprop.integration import integrate
from imuprop.model import GyroStream
from imuprop.options import RunSpec, TimingPolicy

CONING = {"half_angle_deg": 20.0, "coning_rate_rad_s": 10.0}


def max_error_deg(m: sim.SimulatedMotion, **options: object) -> float:
    traj = integrate(sim.to_stream(m, increments=True), initial=m.quat_wxyz[0], **options)  # type: ignore[arg-type]
    return float(np.degrees(so3.geodesic_angle(traj.quat_wxyz, m.quat_wxyz)).max())


def observed_orders(motion: str, omega: str, **params: object) -> list[float]:
    errors = [
        max_error_deg(sim.motion(motion, rate_hz=r, duration_s=5.0, **params), omega=omega)
        for r in (100, 200, 400, 800)
    ]
    return [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]


def test_simulated_increments_equal_the_closed_form_integral_of_coning() -> None:
    """For coning, ω_b = Ω(−sinβ·sin Ωτ, sinβ·cos Ωτ, −(1 − cosβ)), whose integral is closed form."""
    m = sim.motion("coning", rate_hz=200.0, duration_s=2.0, jitter=0.3, **CONING)
    beta, big_omega = math.radians(20.0), 10.0
    tau = (m.t_ns - m.t_ns[0]) * 1e-9
    lo = np.concatenate([[tau[0] - (tau[1] - tau[0])], tau[:-1]])
    expected = np.stack(
        [
            math.sin(beta) * (np.cos(big_omega * tau) - np.cos(big_omega * lo)),
            math.sin(beta) * (np.sin(big_omega * tau) - np.sin(big_omega * lo)),
            -(1.0 - math.cos(beta)) * big_omega * (tau - lo),
        ],
        axis=1,
    )
    expected[0] = 0.0  # before the first stamp the body is at rest (still_s = 0: the motion starts there)
    np.testing.assert_allclose(sim.delta_angles(m)[1:], expected[1:], rtol=0, atol=1e-14)


@pytest.mark.parametrize(("motion", "params"), [("coning", CONING), ("euler-sine", {})])
def test_plain_increments_are_second_order_and_the_coning_correction_third(
    motion: str, params: dict[str, float]
) -> None:
    assert observed_orders(motion, "delta", **params) == pytest.approx([2.0] * 3, abs=0.1)
    assert observed_orders(motion, "coning", **params) == pytest.approx([3.0] * 3, abs=0.45)


def test_the_coning_correction_gains_orders_of_magnitude_on_coning() -> None:
    m = sim.motion("coning", rate_hz=200.0, duration_s=5.0, **CONING)
    plain, corrected = max_error_deg(m, omega="delta"), max_error_deg(m, omega="coning")
    assert plain > 0.05  # the coning error the plain exponential leaves
    assert plain / corrected > 300


def test_a_fixed_axis_is_exact_with_or_without_the_correction() -> None:
    """Increments about one fixed axis commute: each exponential is the exact rotation."""
    m = sim.motion("constant", rate_hz=50.0, duration_s=20.0, jitter=0.4)
    for omega in ("delta", "coning"):
        assert max_error_deg(m, omega=omega) < 1e-10


def test_rates_and_their_exact_increments_give_the_same_orientation_within_the_orders() -> None:
    gaps = []
    for rate in (200.0, 400.0):
        m = sim.motion("coning", rate_hz=rate, duration_s=5.0, **CONING)
        from_rates = integrate(sim.to_stream(m), initial=m.quat_wxyz[0])  # quat/exp/cubic, fourth order
        from_increments = integrate(sim.to_stream(m, increments=True), initial=m.quat_wxyz[0])  # coning
        gaps.append(float(np.degrees(so3.geodesic_angle(from_rates.quat_wxyz, from_increments.quat_wxyz)).max()))
    assert gaps[0] < 2e-4
    assert math.log2(gaps[0] / gaps[1]) > 2.5  # the gap closes at the lower (third) order


def test_quaternion_and_matrix_products_agree() -> None:
    stream = sim.to_stream(sim.motion("euler-sine", rate_hz=100.0, duration_s=10.0, jitter=0.2), increments=True)
    q = integrate(stream, method="quat")
    r = integrate(stream, method="matrix")
    assert float(so3.geodesic_angle(q.quat_wxyz, r.quat_wxyz).max()) < 1e-12
    assert r.orthogonality_error is not None
    assert float(np.abs(r.orthogonality_error).max()) < 1e-13


def test_world_frame_increments_take_the_correction_with_the_other_sign() -> None:
    m = sim.motion("coning", rate_hz=200.0, duration_s=5.0, frame="world", **CONING)
    good = max_error_deg(m, omega="coning", omega_frame="world")
    assert good < 2e-4
    assert max_error_deg(m, omega="delta", omega_frame="world") / good > 300


def test_a_bias_in_the_increments_is_fitted(tmp_path: Path) -> None:
    bias = np.array([0.002, -0.001, 0.0015])
    m = sim.motion("euler-sine", rate_hz=200.0, duration_s=20.0, bias_rad_s=list(bias))
    report = imuprop.compare(sim.to_stream(m, increments=True), bias="fit")
    assert report.bias.fit_run == "quat/exp/coning"
    np.testing.assert_allclose(report.bias.rad_s, bias, atol=1e-7)
    assert [r.label for r in report.runs] == ["quat/exp/coning", "matrix/exp/coning"]


def test_a_gap_split_keeps_each_segments_increments() -> None:
    m = sim.motion("coning", rate_hz=200.0, duration_s=4.0, **CONING)
    stream = sim.to_stream(m, increments=True)
    keep = np.r_[0:300, 340 : len(m)]  # 40 samples lost: a 0.2 s gap
    cut = GyroStream(
        t_ns=stream.t_ns[keep],
        omega_b=stream.omega_b[keep],
        dtheta_b=stream.dtheta_b[keep] if stream.dtheta_b is not None else None,
        source="cut.csv",
        format="csv",
        reference=stream.reference,
    )
    report = imuprop.compare(cut, policy=TimingPolicy(on_gap="split"))
    assert report.stream.gaps == 1
    for run in report.runs:
        assert run.drift is not None
        assert run.drift.max_deg < 1e-3  # each side restarts from the reference: no bridged gap


def test_rate_models_are_refused_on_increments_and_increment_models_on_rates() -> None:
    m = sim.motion("constant", rate_hz=100.0, duration_s=1.0)
    with pytest.raises(ConfigError, match=r"holds rotation increments .* expected omega='coning' or omega='delta'"):
        integrate(sim.to_stream(m, increments=True), omega="linear")
    with pytest.raises(ConfigError, match="holds rates; expected omega='zoh'"):
        integrate(sim.to_stream(m), omega="coning")
    with pytest.raises(ConfigError, match=r"runs euler/rk4: .* expected solver='exp'"):
        imuprop.compare(sim.to_stream(m, increments=True), runs="euler")
    # Once a ValueError: the reason was raised as about the solver without starting with its name.
    with pytest.raises(ConfigError, match=r"^solver 'rk4': rotation increments .* expected solver='exp'"):
        integrate(sim.to_stream(m, increments=True), solver="rk4", omega="coning")


def test_a_rate_model_named_is_refused_on_increments_and_one_left_out_takes_theirs() -> None:
    increments = sim.to_stream(sim.motion("constant", rate_hz=100.0, duration_s=1.0), increments=True)
    with pytest.raises(ConfigError, match=r"runs quat/exp/cubic: .* omega 'cubic' .* has no rates to model"):
        imuprop.compare(increments, runs="quat/exp/cubic")
    report = imuprop.compare(increments, runs="quat,matrix/exp")
    assert [r.label for r in report.runs] == ["quat/exp/coning", "matrix/exp/coning"]
    report = imuprop.compare(increments, runs=[RunSpec.with_defaults("quat", "exp", "delta")])
    assert [r.label for r in report.runs] == ["quat/exp/delta"]


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_increments_are_recognised_from_the_header(tmp_path: Path) -> None:
    stream = imuprop.read(
        write(
            tmp_path / "d.csv", "t_ns,dtheta_x_deg,dtheta_y_deg,dtheta_z_deg\n0,0,0,0\n10000000,1,2,3\n30000000,2,0,0\n"
        )
    )
    assert stream.dtheta_b is not None
    np.testing.assert_allclose(stream.dtheta_b, np.radians([[0, 0, 0], [1, 2, 3], [2, 0, 0]]), rtol=0, atol=0)
    np.testing.assert_allclose(stream.omega_b[1:], np.radians([[100, 200, 300], [100, 0, 0]]), rtol=1e-15)
    assert stream.meta["gyro_input"] == "delta-angle"


def test_csv_increments_by_option_and_their_unit_errors(tmp_path: Path) -> None:
    log = write(tmp_path / "a.csv", "time_ns,a,b,c\n0,0,0,0\n5000000,0.01,0,0\n10000000,0.01,0,0\n")
    stream = imuprop.read(log, gyro_cols=("a", "b", "c"), input="delta-angle", gyro_unit="rad")
    assert stream.dtheta_b is not None
    np.testing.assert_array_equal(stream.dtheta_b[:, 0], [0.0, 0.01, 0.01])
    with pytest.raises(UnitsError, match=r"delta-angle columns a, b, c state no unit; expected gyro_unit='rad\|deg'"):
        imuprop.read(log, gyro_cols=("a", "b", "c"), input="delta-angle")
    with pytest.raises(ConfigError, match="input 'angles': expected rate or delta-angle"):
        imuprop.read(log, input="angles")


def test_simulate_writes_a_delta_angle_log_that_compare_reads(tmp_path: Path) -> None:
    log = tmp_path / "coning.csv"
    runner = CliRunner()
    made = runner.invoke(cli, ["simulate", "coning", "-o", str(log), "--duration", "3", "--delta-angle",
                               "--param", "half_angle_deg=20", "--param", "coning_rate_rad_s=10"])  # fmt: skip
    assert made.exit_code == 0, made.output
    assert log.read_text().splitlines()[0].startswith("t_ns,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad,qw")
    stream = imuprop.read(log)
    m = sim.motion("coning", rate_hz=200.0, duration_s=3.0, **CONING)
    assert stream.dtheta_b is not None
    np.testing.assert_array_equal(stream.dtheta_b, sim.delta_angles(m))  # repr round-trips every float
    res = runner.invoke(cli, ["compare", str(log), "--runs", "quat/exp/delta,quat/exp/coning"])
    assert res.exit_code == 0, res.output
    rows = {line.split()[0]: float(line.split()[2]) for line in res.output.splitlines()[1:3]}
    assert rows["quat/exp/delta"] > 100 * rows["quat/exp/coning"]
    refused = runner.invoke(cli, ["simulate", "coning", "-o", str(tmp_path / "c.bag"), "--delta-angle"])
    assert refused.exit_code == 2
    assert "writes CSV logs only" in refused.output
