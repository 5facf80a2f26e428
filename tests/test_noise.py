"""`imuprop noise`: Allan deviation coefficients recovered from simulated still logs of known noise,
the outputs, the warnings, a real recording's still start, and the drift envelope in `compare`."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from imuprop import simulate
from imuprop.cli import cli
from imuprop.envelope import load_noise, noise_model, sigma_deg
from imuprop.noise import characterise, select_interval
from imuprop.pipeline import run
from imuprop.readers import read
from imuprop.simulate.logs import write_log

ARW, RRW = 1e-3, 1e-3  # rad/√s, rad/s/√s: they cross at τ = √3·N/K ≈ 1.7 s


@pytest.fixture(scope="module")
def long_still() -> simulate.SimulatedMotion:
    """Two hours at 20 Hz of white rate noise plus a random-walking bias."""
    return simulate.motion("still", rate_hz=20.0, duration_s=7200.0, arw_rad_sqrt_s=ARW, bias_walk_rad_s2=RRW, seed=1)


def test_arw_and_rate_random_walk_are_recovered_within_10_percent(long_still: simulate.SimulatedMotion) -> None:
    result = characterise(simulate.to_stream(long_still))
    n = np.array([a.arw_rad_sqrt_s for a in result.axes])
    k = np.array([a.rate_random_walk_rad_s_sqrt_s for a in result.axes])
    np.testing.assert_allclose(n, ARW, rtol=0.05)
    # K rests on the few long clusters of one realisation: each axis is one sample of it.
    assert abs(k.mean() / RRW - 1.0) < 0.10
    np.testing.assert_allclose(k, RRW, rtol=0.2)
    assert result.warnings == ()
    # The Allan deviation at τ = 1 s of white noise alone would be N; here K adds √(1/3)·K.
    at_1s = int(np.argmin(np.abs(result.tau_s - 1.0)))
    expected = math.sqrt(ARW**2 / result.tau_s[at_1s] + RRW**2 * result.tau_s[at_1s] / 3.0)
    np.testing.assert_allclose(result.adev_rad_s[:, at_1s], expected, rtol=0.1)


def test_white_noise_alone_has_no_rate_random_walk_and_a_floor_below_n() -> None:
    m = simulate.motion("still", rate_hz=100.0, duration_s=600.0, arw_rad_sqrt_s=3e-4, seed=4)
    result = characterise(simulate.to_stream(m))
    for a in result.axes:
        assert abs(a.arw_rad_sqrt_s / 3e-4 - 1.0) < 0.05
        assert a.rate_random_walk_rad_s_sqrt_s < 0.1 * 3e-4
    (short,) = [w for w in result.warnings if "short" in w]
    assert f"τ reaches {result.tau_s[-1]:.3g} s;" in short  # the curve's own last τ, as the summary says


def test_a_still_interval_too_short_to_judge_is_not_called_moving(tmp_path: Path) -> None:
    # The still start of a turning log, 1 s: the still mask judges nothing within 0.6 s of either end, and
    # "0 % of it is at rest" was said of the interval the command had just found still.
    log = tmp_path / "still_start.csv"
    m = simulate.motion("euler-sine", duration_s=12.0, still_s=2.0, bias_rad_s=(0.01, -0.02, 0.005), noise_rad_s=1e-3)
    write_log(log, simulate.to_stream(m, source=str(log)))
    res = CliRunner().invoke(cli, ["noise", str(log), "--interval", "still"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "not still" not in res.output
    assert "is short" in res.output
    assert "not still" in CliRunner().invoke(cli, ["noise", str(log)], catch_exceptions=False).output


def test_noise_cli_writes_json_csv_and_png_and_warns_on_motion(tmp_path: Path) -> None:
    log = tmp_path / "moving.csv"
    m = simulate.motion("euler-sine", duration_s=30.0, arw_rad_sqrt_s=1e-3, seed=2)
    write_log(log, simulate.to_stream(m, source=str(log)))
    out = {s: tmp_path / f"noise.{s}" for s in ("json", "csv", "png")}
    args = ["noise", str(log), "--json", str(out["json"]), "--csv", str(out["csv"]), "--png", str(out["png"])]
    res = CliRunner().invoke(cli, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "not still" in res.output
    assert "--interval still" in res.output  # the command's flag, not the library's parameter
    data = json.loads(out["json"].read_text())
    assert len(data["arw_rad_sqrt_s"]) == 3
    np.testing.assert_allclose(data["arw_deg_sqrt_h"], np.degrees(data["arw_rad_sqrt_s"]) * 60.0)
    rows = list(csv.reader(out["csv"].open()))
    assert rows[0][:4] == ["tau_s", "adev_x_rad_s", "adev_y_rad_s", "adev_z_rad_s"]
    assert len(rows) > 10
    assert out["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = CliRunner().invoke(cli, ["noise", str(log), "--png", str(tmp_path / "x.jpg")])
    assert bad.exit_code == 1


def test_uneven_rate_is_warned() -> None:
    m = simulate.motion("still", rate_hz=100.0, duration_s=60.0, arw_rad_sqrt_s=1e-3, jitter=0.3, seed=3)
    assert any("uneven" in w for w in characterise(simulate.to_stream(m)).warnings)


@pytest.mark.realdata
def test_noise_of_the_still_start_of_a_real_mems_recording(realdata: Path) -> None:
    stream = read(realdata / "x-io-fusion" / "sensor_data.csv")
    result = characterise(select_interval(stream, "0.6,12.6"))
    for a in result.axes:
        # A consumer MEMS gyro: angle random walk of 0.1 … 3 °/√h (3e-5 … 9e-4 rad/√s).
        assert 3e-5 < a.arw_rad_sqrt_s < 9e-4
        assert a.bias_instability_rad_s < 5e-3
    assert any("uneven" in w for w in result.warnings)
    (short,) = [w for w in result.warnings if "short" in w]
    assert f"τ reaches {result.tau_s[-1]:.3g} s;" in short  # the curve's own last τ, as the summary says


# --- the envelope -----------------------------------------------------------------------------------


def test_envelope_is_the_sum_of_the_three_random_walks() -> None:
    model = noise_model(arw=1e-3, bias_instability=1e-4, rate_random_walk=1e-5)
    t = np.array([1.0, 100.0])
    var = 3 * (1e-6 * t + (0.664 * 1e-4 * t) ** 2 + 1e-10 * t**3 / 3.0)
    np.testing.assert_allclose(sigma_deg(model, t), np.degrees(np.sqrt(var)), rtol=1e-3)


def test_envelope_matches_the_spread_of_simulated_runs() -> None:
    # White rate noise alone: the angle error's RMS over many runs is N·√(3T).
    finals = []
    for seed in range(40):
        m = simulate.motion("still", rate_hz=100.0, duration_s=20.0, arw_rad_sqrt_s=2e-3, seed=seed)
        finals.append(run(simulate.to_stream(m)).report.runs[0].drift.final_deg)  # type: ignore[union-attr]
    rms = math.sqrt(float(np.mean(np.square(finals))))
    predicted = float(sigma_deg(noise_model(arw=2e-3), [20.0])[0])
    assert abs(rms / predicted - 1.0) < 0.25


def test_compare_sets_the_drift_against_the_envelope_of_a_noise_file(tmp_path: Path) -> None:
    still = tmp_path / "still.csv"
    write_log(still, simulate.to_stream(simulate.motion("still", duration_s=60.0, arw_rad_sqrt_s=2e-3, seed=8)))
    noise_json = tmp_path / "noise.json"
    assert CliRunner().invoke(cli, ["noise", str(still), "--json", str(noise_json)]).exit_code == 0
    assert load_noise(noise_json).arw_rad_sqrt_s[0] == pytest.approx(2e-3, rel=0.1)
    log = tmp_path / "sine.csv"
    m = simulate.motion("euler-sine", duration_s=20.0, arw_rad_sqrt_s=2e-3, bias_rad_s=(0.01, 0, 0), seed=9)
    write_log(log, simulate.to_stream(m, source=str(log)))
    report = tmp_path / "r.json"
    args = ["compare", str(log), "--reference", str(log), "--bias", "fit", "--noise", str(noise_json)]
    res = CliRunner().invoke(cli, [*args, "--report", str(report)], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    env = json.loads(report.read_text())["envelope"]
    assert env["verdict"] in ("inside 1σ", "inside 3σ")
    assert env["sigma3_deg"] == pytest.approx(3 * env["sigma1_deg"])
    assert "envelope" in res.output
    both = CliRunner().invoke(cli, [*args, "--arw", "1e-3"])
    assert both.exit_code == 2


def test_each_run_carries_the_envelope_for_the_figures() -> None:
    from imuprop.writers.plots import predicted_envelope

    m = simulate.motion("euler-sine", duration_s=10.0, arw_rad_sqrt_s=1e-3, seed=2)
    result = run(simulate.to_stream(m), runs="quat,euler", noise=noise_model(arw=1e-3))
    for out in result.runs:
        shaded = predicted_envelope(out)
        assert shaded is not None
        t_ns, bound = shaded
        np.testing.assert_array_equal(t_ns, out.trajectory.t_ns)
        assert bound[0] == 0.0
        t_end = (t_ns[-1] - t_ns[0]) * 1e-9
        assert bound[-1] == pytest.approx(3 * np.degrees(1e-3 * math.sqrt(3 * t_end)))
    assert result.report.envelope is not None
    assert result.report.envelope.sigma3_deg == pytest.approx(bound[-1], rel=1e-6)
    assert "predicted_drift" not in json.dumps(result.report.to_dict())


def test_the_axes_and_the_still_share_are_measured_on_threads_as_on_one(monkeypatch: pytest.MonkeyPatch) -> None:
    """Three Allan curves and the still mask, on the process's threads: the result one thread gives."""
    import threading

    from imuprop import noise

    m = simulate.motion("still", duration_s=120.0, arw_rad_sqrt_s=1e-3, seed=4)
    stream = simulate.to_stream(m)
    turning = stream.omega_b.copy()
    turning[6000:19000, 2] += 0.5  # a turn over half the log: the still share is below 0.9 and said
    stream = stream.replace(omega_b=turning)
    names: list[str] = []
    share = noise._still_share

    def seen(s: object) -> float | None:
        names.append(threading.current_thread().name)
        return share(s)  # type: ignore[arg-type]

    monkeypatch.setattr(noise, "_still_share", seen)
    monkeypatch.setattr(noise, "threads", lambda: 2)
    on_two = characterise(stream)
    monkeypatch.setattr(noise, "threads", lambda: 1)
    on_one = characterise(stream)
    assert names[0].startswith("imuprop-noise")
    assert names[1] == threading.current_thread().name
    assert json.dumps(on_two.to_dict(), sort_keys=True) == json.dumps(on_one.to_dict(), sort_keys=True)
    assert any("not still" in w for w in on_two.warnings)


@pytest.mark.parametrize("seed", range(3))
def test_a_curve_rising_faster_than_noise_is_called_motion_and_rate_random_walk_is_not(seed: int) -> None:
    from imuprop.noise import MAX_NOISE_SLOPE

    walk = simulate.motion(
        "still", rate_hz=100.0, duration_s=120.0, arw_rad_sqrt_s=1e-6, bias_walk_rad_s2=1e-3, seed=seed
    )
    result = characterise(simulate.to_stream(walk))  # σ(τ) rises as τ^0.5: noise
    assert not [w for w in result.warnings if "rises as" in w]
    assert all(a.rate_random_walk_rad_s_sqrt_s == pytest.approx(1e-3, rel=0.3) for a in result.axes)
    moving = simulate.motion("euler-sine", rate_hz=100.0, duration_s=60.0, arw_rad_sqrt_s=1e-3, seed=seed)
    (rises,) = [w for w in characterise(simulate.to_stream(moving)).warnings if "rises as" in w]
    slope = float(rises.split("τ^")[1].split()[0])
    assert slope > MAX_NOISE_SLOPE
    assert rises.endswith("the figures are not the gyro's noise (choose interval='still' or T0,T1)")


@pytest.mark.realdata
def test_a_flight_log_mostly_at_rest_by_the_still_mask_is_still_called_moving(realdata: Path) -> None:
    # The PX4 log (|ω| up to 3.29 rad/s, README) is 93 % still by the gyro and accelerometer, above the 90 %
    # the still share asks, yet its motion makes every figure (N came out 0, B 1700°/h): the curve says so.
    stream = read(realdata / "px4-ulog" / "sample.ulg")
    result = characterise(stream)
    assert not [w for w in result.warnings if "not still" in w]
    assert [w for w in result.warnings if "rises as" in w]
    still = characterise(select_interval(stream, "still"))
    assert not [w for w in still.warnings if "rises as" in w]
    assert all(0 < a.arw_rad_sqrt_s < 1e-3 for a in still.axes)
