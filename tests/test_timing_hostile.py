"""Corrupted and misleading input: implausible rates, clock jumps, rates and stamps in the wrong unit."""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from numpy.typing import NDArray

from imuprop.cli import cli
from imuprop.errors import ConfigError, InputError, TimingError
from imuprop.model import GyroStream
from imuprop.options import IMPLAUSIBLE_RATE_RAD_S, TimingPolicy, parse_bias
from imuprop.propagate import screen_rows
from imuprop.quality import abs_omega_range, detect, finite_rows, repair

DT_NS = 5_000_000
OMEGA = np.array([0.1, 0.2, 0.3])  # rad/s, constant: the orientation after T s is exp(T·ω) exactly


def constant_csv(path: Path, n: int = 200, spike: tuple[int, float] | None = None) -> Path:
    """A CSV of ``n`` samples at 200 Hz of constant ω, one cell of row ``spike[0]`` replaced by ``spike[1]``."""
    lines = ["t_ns,wx_rad_s,wy_rad_s,wz_rad_s"]
    for k in range(n):
        wx = spike[1] if spike is not None and k == spike[0] else OMEGA[0]
        lines.append(f"{k * DT_NS},{float(wx)!r},{float(OMEGA[1])!r},{float(OMEGA[2])!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


def stream_with(omega_b: NDArray[np.float64], t_ns: NDArray[np.int64] | None = None) -> GyroStream:
    n = omega_b.shape[0]
    t = np.arange(n, dtype=np.int64) * DT_NS if t_ns is None else t_ns
    return GyroStream(t_ns=t, omega_b=omega_b, source="s.csv", format="csv")


# --- implausible rates -----------------------------------------------------------------


@pytest.mark.parametrize("value", [1e200, 1e160, -5e4])
def test_an_implausible_rate_is_an_event_and_dropped_like_a_nonfinite_one(value: float) -> None:
    omega = np.tile(OMEGA, (200, 1))
    omega[50, 0] = value
    events = [e for e in detect(stream_with(omega)) if e.kind == "implausible"]
    assert len(events) == 1
    assert events[0].data["index"] == 50
    assert events[0].data["count"] == 1
    assert events[0].data["max_abs_rad_s"] == abs(value)
    repaired, marked = repair(stream_with(omega))
    assert len(repaired) == 199
    assert 50 * DT_NS not in repaired.t_ns
    assert [e.data["action"] for e in marked if e.kind == "implausible"] == ["dropped"]
    with pytest.raises(TimingError, match=r"sample 50 \(t_ns=250000000\).*implausible"):
        repair(stream_with(omega), TimingPolicy(on_nonfinite="error"))


def test_rates_of_a_fast_gyro_in_deg_s_read_as_rad_s_are_not_implausible() -> None:
    # 4000 deg/s, the largest MEMS full scale, misread as rad/s: a units matter, not corruption.
    omega = np.tile(OMEGA, (200, 1))
    omega[::2, 2] = 4000.0
    assert IMPLAUSIBLE_RATE_RAD_S > 4000.0
    assert not [e for e in detect(stream_with(omega)) if e.kind == "implausible"]


def test_the_omega_range_includes_a_huge_finite_sample_without_overflow() -> None:
    omega = np.tile(OMEGA, (5, 1))
    omega[2] = [1e200, 1e200, 0.0]
    omega[3] = [np.nan, 0.0, 0.0]
    lo, hi = abs_omega_range(omega)  # type: ignore[misc]
    assert lo == pytest.approx(float(np.linalg.norm(OMEGA)), rel=1e-15)
    assert hi == pytest.approx(1e200 * np.sqrt(2.0), rel=1e-15)


@pytest.mark.parametrize("seed", range(3))
def test_the_omega_range_is_the_smallest_and_largest_row_norm(seed: int) -> None:
    """Against math.hypot row by row, over rows of every magnitude, zeros, NaN and ±inf."""
    import math

    rng = np.random.default_rng(seed)
    omega = rng.normal(size=(2000, 3)) * 10.0 ** rng.uniform(-300, 300, size=(2000, 1))
    omega[rng.integers(0, 2000, 20)] = 0.0
    omega[rng.integers(0, 2000, 20), rng.integers(0, 3, 20)] = np.nan
    omega[rng.integers(0, 2000, 5), 1] = np.inf
    norms = [math.hypot(*map(float, row)) for row in omega if np.isfinite(row).all()]
    lo, hi = abs_omega_range(omega)  # type: ignore[misc]
    assert lo == pytest.approx(min(norms), rel=1e-15, abs=0.0)
    assert hi == pytest.approx(max(norms), rel=1e-15)
    assert abs_omega_range(np.full((3, 3), np.nan)) is None


def test_integrate_with_a_spike_ends_where_the_clean_stream_minus_that_sample_ends(tmp_path: Path) -> None:
    spiked = constant_csv(tmp_path / "spike.csv", spike=(100, 1e160))
    out, report = tmp_path / "out.csv", tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["integrate", str(spiked), "-o", str(out), "--report", str(report)])
    assert result.exit_code == 0, result.output
    doc = json.loads(report.read_text())
    q = np.array(doc["runs"][0]["final_quat_wxyz"])
    assert np.all(np.isfinite(q))
    # The dropped sample is bridged by its neighbours' constant ω: still exp(T·ω) over 199 intervals.
    half = 0.5 * OMEGA * 199 * DT_NS * 1e-9
    angle = float(np.linalg.norm(half))
    expect = np.concatenate(([np.cos(angle)], np.sin(angle) * half / angle))
    assert np.allclose(q, expect, atol=1e-12)
    assert [e["kind"] for e in doc["events"]].count("implausible") == 1
    assert "implausible" in result.output


def test_rows_whose_sum_overflows_are_finite_and_say_nothing() -> None:
    """Entries near the largest float sum to inf: the rows are checked again, and numpy prints no warning."""
    values = np.array([[1.7e308, 1.7e308, 0.0], [1.7e308, -1.7e308, np.inf], [-1.7e308, -1.7e308, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = finite_rows(values)
    assert ok.tolist() == [True, False, True]


def test_the_gimbal_screen_of_a_diverging_run_says_nothing() -> None:
    """States of a forward-Euler run left to diverge square to inf: they are not near gimbal lock, silently."""
    quat = np.array([[1e200, 1e200, 1e200, 1e200], [np.inf, 0.0, np.inf, 0.0], [0.6, 0.0, 0.8, 0.0]])
    runs = np.zeros((4, 2), dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        last, n_runs = screen_rows(quat, 10, 0.9, in_run=False, n_runs=0, runs=runs)
    assert (last, n_runs) == (True, 1)  # |sin pitch| = 0.96 on the last row only
    assert runs[0].tolist() == [12, 12]


def test_a_bias_beyond_any_gyro_range_is_refused() -> None:
    with pytest.raises(ConfigError, match="within ±10000 rad/s"):
        parse_bias("1e300,0,0")
    with pytest.raises(ConfigError, match="within ±10000 rad/s"):
        parse_bias(np.array([0.0, -2e4, 0.0]))
    assert np.array_equal(parse_bias("0.1,0,-0.2"), [0.1, 0.0, -0.2])


def test_a_trajectory_gone_non_finite_is_an_error_not_a_small_drift() -> None:
    from imuprop.integration import integrate
    from imuprop.segments import check_finite as _check_finite

    stream = stream_with(np.tile(OMEGA, (50, 1)))
    traj = integrate(stream)
    _check_finite(traj, stream, np.zeros(3))  # a finite run passes
    quat = traj.quat_wxyz.copy()
    quat[30:] = np.nan
    broken = dataclasses.replace(traj, quat_wxyz=quat)
    with pytest.raises(InputError, match=r"non-finite at t_ns=150000000 \(sample 30, \|omega - bias\| = 0.374166"):
        _check_finite(broken, stream, np.zeros(3))


# --- the stream block of a reordered stream --------------------------------------------


def test_the_stream_block_of_a_shuffled_stream_describes_it_in_time_order(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    order = rng.permutation(200)
    rows = ["t_ns,wx_rad_s,wy_rad_s,wz_rad_s"] + [f"{k * DT_NS},0.1,0.2,0.3" for k in order.tolist()]
    (tmp_path / "shuffled.csv").write_text("\n".join(rows) + "\n")
    report = tmp_path / "r.json"
    args = ["integrate", str(tmp_path / "shuffled.csv"), "-o", str(tmp_path / "o.csv"), "--report", str(report)]
    result = CliRunner().invoke(cli, [*args, "--on-backwards", "sort"])
    assert result.exit_code == 0, result.output
    doc = json.loads(report.read_text())
    s = doc["stream"]
    assert (s["t0_ns"], s["t1_ns"], s["samples"]) == (0, 199 * DT_NS, 200)
    assert s["rate_hz"] == pytest.approx(200.0, rel=1e-12)
    assert s["dt_ns"] == {"min": DT_NS, "median": DT_NS, "max": DT_NS}
    assert s["time_order"] == "sorted"
    assert s["backwards"] == int(np.count_nonzero(np.diff(order) < 0))
    assert "jitter" not in [e["kind"] for e in doc["events"]]
    assert "+-" not in result.output


# --- clock jumps ---------------------------------------------------------------------------


def test_a_forward_clock_jump_is_refused_by_bridge_and_split_by_split(tmp_path: Path) -> None:
    t = np.arange(60, dtype=np.int64) * DT_NS
    t[20:] += 1_700_000_000 * 1_000_000_000  # stamps since boot, then epoch time
    stream = stream_with(np.tile(OMEGA, (60, 1)), t)
    with pytest.raises(TimingError, match=r"sample 20 \(t_ns=1700000000100000000\).*clock jump.*on_gap='split'"):
        repair(stream)
    repaired, events = repair(stream, TimingPolicy(on_gap="split"))
    assert len(repaired) == 60
    assert [(e.data["index"], e.data["action"]) for e in events if e.kind == "gap"] == [(20, "split")]
    # An ordinary outage of a second is still bridged.
    t2 = np.arange(60, dtype=np.int64) * DT_NS
    t2[20:] += 1_000_000_000
    _, events = repair(stream_with(np.tile(OMEGA, (60, 1)), t2))
    assert [e.data["action"] for e in events if e.kind == "gap"] == ["bridged"]
    path = tmp_path / "jump.csv"
    path.write_text("t_ns,wx_rad_s,wy_rad_s,wz_rad_s\n" + "".join(f"{v},0.1,0.2,0.3\n" for v in t.tolist()))
    result = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(tmp_path / "o.csv")])
    assert result.exit_code == 1
    assert "clock jump" in result.output
    assert "Traceback" not in result.output


# --- timestamps in the wrong unit ----------------------------------------------------------


@pytest.mark.parametrize(("unit", "likely"), [("s", "ns"), ("ms", "ns"), ("ns", "ms")])
def test_a_sample_rate_no_imu_has_is_a_units_event(tmp_path: Path, unit: str, likely: str) -> None:
    # 200 Hz stamps in ns under a header naming s or ms; under "ns", 5 ms stamps written as 5 (200 MHz).
    stamps = [k * DT_NS if unit != "ns" else k * 5 for k in range(100)]
    rows = [f"time [{unit}],wx_rad_s,wy_rad_s,wz_rad_s"] + [f"{v},0.1,0.2,0.3" for v in stamps]
    path = tmp_path / f"in_{unit}.csv"
    path.write_text("\n".join(rows) + "\n")
    report = tmp_path / "r.json"
    result = CliRunner().invoke(cli, ["integrate", str(path), "-o", str(tmp_path / "o.csv"), "--report", str(report)])
    assert result.exit_code == 0, result.output
    units = [e for e in json.loads(report.read_text())["events"] if e["kind"] == "units"]
    assert len(units) == 1
    data = units[0]["data"]
    assert data["test"] == "rate"
    expected_hz = {"s": 1e9 / 5e15, "ms": 1e9 / 5e12, "ns": 2e8}[unit]
    assert data["rate_hz"] == pytest.approx(expected_hz, rel=1e-12)
    assert data["suspected"] == likely


def test_an_ordinary_rate_is_no_units_event() -> None:
    for dt in (10_000_000_000, 10_000):  # 0.1 Hz and 100 kHz, the band's edges
        t = np.arange(50, dtype=np.int64) * dt
        assert not [e for e in detect(stream_with(np.tile(OMEGA, (50, 1)), t)) if e.kind == "units"]


# --- the initial orientation -----------------------------------------------------------------


@pytest.mark.parametrize("text", ["1e300,0,0", "0,-360001,0", "0,0,4e5"])
def test_absurd_initial_angles_are_refused(text: str) -> None:
    from imuprop.options import parse_initial

    with pytest.raises(ConfigError, match=r"initial .*: expected angles within ±360000°"):
        parse_initial(text)


def test_a_thousand_turns_is_still_the_same_orientation() -> None:
    from imuprop.options import parse_initial

    a, b = parse_initial("10,20,359990"), parse_initial("10,20,-10")
    assert abs(float(np.dot(a, b))) == pytest.approx(1.0, abs=1e-9)
