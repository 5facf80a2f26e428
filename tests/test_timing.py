"""Timing and data-quality checks on synthetic streams with anomalies injected at known places."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import Terminal
from numpy.typing import NDArray

from imuprop import simulate as sim
from imuprop import so3
from imuprop.cli import cli
from imuprop.errors import ConfigError, TimingError
from imuprop.integration import integrate
from imuprop.model import Event, GyroStream
from imuprop.options import TimingPolicy
from imuprop.pipeline import run
from imuprop.quality import (
    detect,
    jitter_stats,
    repair,
    saturation_runs,
    summarize,
    summary_lines,
)
from imuprop.segments import segments

RATE_HZ = 100.0
DT_NS = 10_000_000  # 1 / RATE_HZ, exact: simulate's stamps are rint(k · dt)
T0_NS = 1_700_000_000_000_000_000  # an epoch-like start: int64 arithmetic must stay exact


@pytest.fixture(scope="module")
def clean() -> GyroStream:
    """10 s of coning at 100 Hz, uniform stamps, the truth as its reference."""
    m = sim.motion("coning", rate_hz=RATE_HZ, duration_s=10.0, t0_ns=T0_NS)
    return sim.to_stream(m, source="clean.csv")


def with_samples(
    stream: GyroStream, t_ns: NDArray[np.int64], omega_b: NDArray[np.float64], **more: object
) -> GyroStream:
    return GyroStream(t_ns=t_ns, omega_b=omega_b, source=stream.source, format="csv", **more)  # type: ignore[arg-type]


def kinds(events: Iterable[Event]) -> dict[str, int]:
    out: dict[str, int] = {}
    for e in events:
        out[e.kind] = out.get(e.kind, 0) + 1
    return out


# --- a clean stream --------------------------------------------------------------


def test_clean_stream_has_no_events_and_repair_changes_nothing(clean: GyroStream) -> None:
    assert np.all(np.diff(clean.t_ns) == DT_NS)
    assert detect(clean) == []
    repaired, events = repair(clean)
    assert events == []
    assert np.array_equal(repaired.t_ns, clean.t_ns)
    assert np.array_equal(repaired.omega_b, clean.omega_b)
    s = summarize(clean, events)
    assert (s.gaps, s.duplicates, s.backwards, s.nonfinite, s.saturated) == (0, 0, 0, 0, 0)
    assert s.dt_median_ns == DT_NS
    assert s.rate_hz == pytest.approx(RATE_HZ, rel=1e-12)
    assert s.jitter["off_median_fraction"] == 0.0
    assert s.repairs == ()


def test_policy_rejects_unknown_choices() -> None:
    with pytest.raises(ConfigError, match="on_gap nope: expected one of bridge, split, error"):
        TimingPolicy(on_gap="nope")
    with pytest.raises(ConfigError, match="on_backwards"):
        TimingPolicy(on_backwards="reverse")
    with pytest.raises(ConfigError, match=r"gap_factor 0\.5"):
        TimingPolicy(gap_factor=0.5)


# --- gaps ------------------------------------------------------------------------------


def test_gaps_are_detected_exactly_by_the_factor(clean: GyroStream) -> None:
    # A 50-sample hole (dt = 51 × median) and a 3-sample hole (dt = 4 × median).
    keep = np.r_[0:300, 350:700, 703 : len(clean)]
    s = with_samples(clean, clean.t_ns[keep], clean.omega_b[keep])
    gaps = [e for e in detect(s) if e.kind == "gap"]
    assert len(gaps) == 1
    g = gaps[0]
    assert (g.t0_ns, g.t1_ns) == (int(clean.t_ns[299]), int(clean.t_ns[350]))
    assert g.data["index"] == 300  # index in the stream as read
    assert g.data["dt_ns"] == 51 * DT_NS
    assert g.data["missing"] == 50
    three = [e for e in detect(s, TimingPolicy(gap_factor=3.0)) if e.kind == "gap"]
    assert [(e.t0_ns, e.t1_ns) for e in three] == [
        (int(clean.t_ns[299]), int(clean.t_ns[350])),
        (int(clean.t_ns[699]), int(clean.t_ns[703])),
    ]
    assert summarize(s, three).gaps == 2


def test_gap_error_names_the_first_sample_after_the_gap(clean: GyroStream) -> None:
    keep = np.r_[0:300, 350 : len(clean)]
    s = with_samples(clean, clean.t_ns[keep], clean.omega_b[keep])
    with pytest.raises(TimingError, match=rf"sample 300 \(t_ns={int(clean.t_ns[350])}\).*0\.51 s") as info:
        repair(s, TimingPolicy(on_gap="error"))
    assert "\n" not in str(info.value)
    _, events = repair(s)  # default bridge: flagged, nothing removed
    assert [e.data["action"] for e in events] == ["bridged"]


def test_segments_cut_at_each_gap(clean: GyroStream) -> None:
    keep = np.r_[0:300, 350:600, 650 : len(clean)]
    s = with_samples(clean, clean.t_ns[keep], clean.omega_b[keep])
    repaired, events = repair(s, TimingPolicy(on_gap="split"))
    parts = segments(repaired, events)
    assert parts == [slice(0, 300), slice(300, 550), slice(550, len(keep))]
    assert segments(clean, []) == [slice(0, len(clean))]


# --- duplicates ---------------------------------------------------------------------------


def _with_duplicates(clean: GyroStream) -> tuple[GyroStream, NDArray[np.int64]]:
    """Copies of samples 100 (once) and 300 (twice), and a second reading at 200's stamp."""
    idx = np.r_[0:101, 100, 101:201, 200, 201:301, 300, 300, 301 : len(clean)]
    t = clean.t_ns[idx]
    omega = clean.omega_b[idx].copy()
    omega[202] += 0.5  # the second sample at 200's stamp reads differently
    return with_samples(clean, t, omega), idx


def test_duplicates_detected_with_counts_and_whether_values_repeat(clean: GyroStream) -> None:
    s, _ = _with_duplicates(clean)
    dups = [e for e in detect(s) if e.kind == "duplicate"]
    assert [(e.t0_ns, e.data["count"], e.data["values_equal"]) for e in dups] == [
        (int(clean.t_ns[100]), 1, True),
        (int(clean.t_ns[200]), 1, False),
        (int(clean.t_ns[300]), 2, True),
    ]
    assert [e.data["index"] for e in dups] == [101, 202, 303]
    assert summarize(s, dups).duplicates == 4


def test_dropped_duplicates_give_the_clean_stream_and_its_integration(clean: GyroStream) -> None:
    s, _ = _with_duplicates(clean)
    repaired, events = repair(s, TimingPolicy(on_duplicate="drop"))
    # The first of each group is kept: the clean stream, sample for sample.
    assert np.array_equal(repaired.t_ns, clean.t_ns)
    assert np.array_equal(repaired.omega_b, clean.omega_b)
    assert [e.data["samples_touched"] for e in events] == [1, 1, 2]
    assert list(summarize(s, events).repairs) == [{"kind": "duplicate", "action": "dropped", "events": 3, "samples": 4}]
    a = integrate(repaired, method="quat", solver="exp", omega="cubic")
    b = integrate(clean, method="quat", solver="exp", omega="cubic")
    assert np.array_equal(a.quat_wxyz, b.quat_wxyz)


def test_averaged_duplicates_hold_the_mean_rate(clean: GyroStream) -> None:
    s, _ = _with_duplicates(clean)
    repaired, events = repair(s, TimingPolicy(on_duplicate="average"))
    assert np.array_equal(repaired.t_ns, clean.t_ns)
    expected = clean.omega_b.copy()
    expected[200] += 0.25  # mean of the reading and the reading + 0.5
    np.testing.assert_allclose(repaired.omega_b, expected, rtol=0, atol=1e-15)
    assert [e.data["samples_touched"] for e in events] == [2, 2, 3]


def test_duplicate_error_names_the_first_repeated_sample(clean: GyroStream) -> None:
    s, _ = _with_duplicates(clean)
    with pytest.raises(TimingError, match=rf"clean.csv: sample 101 \(t_ns={int(clean.t_ns[100])}\) repeats"):
        repair(s, TimingPolicy(on_duplicate="error"))


# --- backward steps -------------------------------------------------------------------------


def _swapped(clean: GyroStream, record_clock: bool) -> GyroStream:
    """Samples 400 and 401 recorded in the opposite order of their stamps."""
    idx = np.arange(len(clean))
    idx[[400, 401]] = [401, 400]
    alt = (clean.t_ns + 2_000_000) if record_clock else None  # arrival order: monotonic
    return with_samples(clean, clean.t_ns[idx], clean.omega_b[idx], time_source="header", alt_t_ns=alt)


def test_backward_step_detected(clean: GyroStream) -> None:
    s = _swapped(clean, record_clock=True)
    back = [e for e in detect(s) if e.kind == "backwards"]
    assert len(back) == 1
    assert back[0].data["index"] == 401
    assert (back[0].t0_ns, back[0].t1_ns) == (int(clean.t_ns[400]), int(clean.t_ns[401]))
    assert back[0].data["step_ns"] == -DT_NS


def test_auto_sorts_when_recorded_in_order_and_result_equals_clean(clean: GyroStream) -> None:
    s = _swapped(clean, record_clock=True)
    repaired, events = repair(s)
    assert np.array_equal(repaired.t_ns, clean.t_ns)
    assert np.array_equal(repaired.omega_b, clean.omega_b)
    assert [(e.kind, e.data["action"], e.data["samples_touched"]) for e in events] == [("backwards", "sorted", 2)]
    a = integrate(repaired, method="matrix", solver="rk4", omega="linear")
    b = integrate(clean, method="matrix", solver="rk4", omega="linear")
    assert np.array_equal(a.quat_wxyz, b.quat_wxyz)


def test_auto_refuses_without_a_record_clock(clean: GyroStream) -> None:
    s = _swapped(clean, record_clock=False)
    with pytest.raises(
        TimingError,
        match=rf"sample 401 \(t_ns={int(clean.t_ns[400])}\) is earlier than sample 400.*"
        r"no record time.*on_backwards='sort\|drop'",
    ):
        repair(s)
    with pytest.raises(TimingError, match=r"sample 401 .*on_backwards='error'"):
        repair(s, TimingPolicy(on_backwards="error"))
    repaired, _ = repair(s, TimingPolicy(on_backwards="sort"))
    assert np.array_equal(repaired.t_ns, clean.t_ns)


def test_drop_removes_samples_earlier_than_one_already_seen(clean: GyroStream) -> None:
    s = _swapped(clean, record_clock=False)
    repaired, events = repair(s, TimingPolicy(on_backwards="drop"))
    expected = np.delete(np.arange(len(clean)), 400)  # the sample stamped 400 came after 401
    assert np.array_equal(repaired.t_ns, clean.t_ns[expected])
    assert np.array_equal(repaired.omega_b, clean.omega_b[expected])
    assert events[0].data["samples_touched"] == 1


def test_clock_jump_is_not_sorted_automatically_and_sorting_it_reveals_duplicates(clean: GyroStream) -> None:
    # The clock steps back 1 s at sample 500 while samples keep arriving in order.
    t = clean.t_ns.copy()
    t[500:] -= 100 * DT_NS
    s = with_samples(clean, t, clean.omega_b, time_source="header", alt_t_ns=clean.t_ns)
    with pytest.raises(TimingError, match=r"sample 500 .*step back of 0.99 s is a clock jump"):
        repair(s)
    events = detect(s)
    assert kinds(events) == {"backwards": 1, "duplicate": 100}
    repaired, fixed = repair(s, TimingPolicy(on_backwards="sort", on_duplicate="drop"))
    assert np.all(np.diff(repaired.t_ns) > 0)
    assert len(repaired) == len(clean) - 100
    summary = summarize(s, fixed)
    assert (summary.backwards, summary.duplicates) == (1, 100)
    # Counts in the report are those of the events, kind by kind.
    assert summary.to_dict()["duplicates"] == sum(e.data["count"] for e in fixed if e.kind == "duplicate")


# --- non-finite rows ----------------------------------------------------------------------------


def _with_nonfinite(clean: GyroStream) -> GyroStream:
    omega = clean.omega_b.copy()
    omega[50:53, 1] = np.nan
    omega[400, 2] = np.inf
    return with_samples(clean, clean.t_ns, omega)


def test_nonfinite_runs_detected_and_dropped(clean: GyroStream) -> None:
    s = _with_nonfinite(clean)
    bad = [e for e in detect(s) if e.kind == "nonfinite"]
    assert [(e.data["index"], e.data["count"], e.t0_ns, e.t1_ns) for e in bad] == [
        (50, 3, int(clean.t_ns[50]), int(clean.t_ns[52])),
        (400, 1, int(clean.t_ns[400]), int(clean.t_ns[400])),
    ]
    repaired, events = repair(s)
    keep = np.delete(np.arange(len(clean)), [50, 51, 52, 400])
    assert np.array_equal(repaired.t_ns, clean.t_ns[keep])
    assert np.array_equal(repaired.omega_b, clean.omega_b[keep])
    assert summarize(s, events).nonfinite == 4
    assert not any(e.kind == "gap" for e in events)  # 4 × dt is below the factor 5


def test_dropping_a_long_nonfinite_run_opens_a_flagged_gap(clean: GyroStream) -> None:
    omega = clean.omega_b.copy()
    omega[600:620] = np.nan
    s = with_samples(clean, clean.t_ns, omega)
    _, events = repair(s)
    gaps = [e for e in events if e.kind == "gap"]
    assert len(gaps) == 1
    assert (gaps[0].t0_ns, gaps[0].t1_ns) == (int(clean.t_ns[599]), int(clean.t_ns[620]))
    assert gaps[0].data["index"] == 620
    assert gaps[0].data["opened_by_repair"] is True


def test_nonfinite_error_names_the_first_bad_sample(clean: GyroStream) -> None:
    with pytest.raises(TimingError, match=rf"sample 50 \(t_ns={int(clean.t_ns[50])}\) has non-finite rates"):
        repair(_with_nonfinite(clean), TimingPolicy(on_nonfinite="error"))


# --- saturation ------------------------------------------------------------------------------------


def test_clipped_axis_reports_every_pinned_run(clean: GyroStream) -> None:
    omega = clean.omega_b.copy()
    full_scale = 0.8 * float(np.abs(omega[:, 0]).max())
    omega[:, 0] = np.clip(omega[:, 0], -full_scale, full_scale)
    s = GyroStream(clean.t_ns, omega, "clipped.bag", "ros1")
    # Independently: the runs of samples at ±full scale.
    pinned = np.abs(omega[:, 0]) == full_scale
    edges = np.diff(np.r_[0, pinned.astype(int), 0])
    expected = list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))
    assert len(expected) > 4
    assert [(r.start, r.stop) for r in saturation_runs(omega)] == expected
    assert {r.basis for r in saturation_runs(omega)} == {"held"}
    sat = [e for e in detect(s) if e.kind == "saturation"]
    assert [(e.data["index"], e.data["index"] + e.data["count"]) for e in sat] == expected
    assert {e.data["axis"] for e in sat} == {"x"}
    assert summarize(s, sat).saturated == int(pinned.sum())
    # The unclipped motion, sinusoids that thin out towards their crests, is not flagged.
    assert saturation_runs(clean.omega_b) == []


def test_constant_axis_is_not_saturation(clean: GyroStream) -> None:
    m = sim.motion("constant", rate_hz=100.0, duration_s=2.0)
    assert saturation_runs(m.omega_b) == []


def _noise_with_two_peaks(step_rad_s: float | None) -> tuple[NDArray[np.float64], float]:
    """Seeded noise whose z maximum is reached at two samples far apart (the EuRoC V1_01 pattern):
    quantised to ``step_rad_s`` when given (EuRoC's ADIS16448 steps 0.04 °/s), and the peak value."""
    rng = np.random.default_rng(3)
    omega = rng.normal(scale=0.1, size=(4000, 3))
    peak = np.deg2rad(48.0)
    if step_rad_s is not None:
        omega = np.round(omega / step_rad_s) * step_rad_s
        peak = round(peak / step_rad_s) * step_rad_s
    omega[1000, 2] = peak
    omega[2500, 2] = -peak
    return omega, peak


@pytest.mark.parametrize("step_rad_s", [None, float(np.deg2rad(0.04))])
def test_largest_value_at_separate_samples_is_not_saturation(clean: GyroStream, step_rad_s: float | None) -> None:
    omega, peak = _noise_with_two_peaks(step_rad_s)
    assert np.count_nonzero(np.abs(omega[:, 2]) == peak) == 2  # the peak, at two separate samples
    assert saturation_runs(omega) == []
    s = with_samples(clean, T0_NS + np.arange(len(omega), dtype=np.int64) * DT_NS, omega)
    assert not [e for e in detect(s) if e.kind == "saturation"]
    # A full scale given makes both samples saturated, each a run of one.
    runs = saturation_runs(omega, full_scale_rad_s=peak)
    assert [(r.start, r.stop, r.axis, r.basis) for r in runs] == [(1000, 1001, 2, "given"), (2500, 2501, 2, "given")]
    sat = [e for e in detect(s, TimingPolicy(full_scale_rad_s=peak)) if e.kind == "saturation"]
    assert [e.data["index"] for e in sat] == [1000, 2500]
    assert all("as given" in e.detail and e.data["full_scale_from"] == "given" for e in sat)
    assert summarize(s, sat).saturated == 2


def test_largest_value_held_over_consecutive_samples_is_saturation() -> None:
    omega, peak = _noise_with_two_peaks(None)
    omega[1001, 2] = peak  # the first peak now lasts two samples
    assert [(r.start, r.stop, r.basis) for r in saturation_runs(omega)] == [(1000, 1002, "held"), (2500, 2501, "held")]


def test_the_converters_last_code_is_saturation_even_for_one_sample() -> None:
    step = float(np.deg2rad(1 / 14.375))  # a 16-bit gyro at 14.375 LSB per °/s: full scale ±39.785 rad/s
    rng = np.random.default_rng(5)
    codes = np.clip(np.round(rng.normal(scale=3000.0, size=(3000, 3))), -30000, 30000)
    codes[[700, 1500], 1] = [32767, -32768]
    omega = codes * step
    runs = saturation_runs(omega)
    assert [(r.start, r.stop, r.axis, r.basis) for r in runs] == [(700, 701, 1, "codes"), (1500, 1501, 1, "codes")]
    assert runs[0].level_rad_s == pytest.approx(39.785, abs=1e-3)
    # One code short of the last one is merely the largest value.
    codes[[700, 1500], 1] = [32766, -32766]
    assert saturation_runs(codes * step) == []


def test_full_scale_must_be_positive(clean: GyroStream, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^full_scale_rad_s -1.0: expected a number > 0"):
        TimingPolicy(full_scale_rad_s=-1.0)
    log = tmp_path / "coning.csv"
    CliRunner().invoke(cli, ["simulate", "coning", "-o", str(log), "--duration", "1"])
    res = CliRunner().invoke(cli, ["info", str(log), "--full-scale", "0"])
    assert res.exit_code == 1
    assert "--full-scale 0.0: expected a number > 0" in res.output


# --- units ----------------------------------------------------------------------------------------------


def test_deg_per_s_numbers_labelled_rad_per_s_are_flagged() -> None:
    m = sim.motion("euler-sine", rate_hz=200.0, duration_s=20.0)
    ok = GyroStream(m.t_ns, m.omega_b, "ok.csv", "csv", meta={"gyro_unit": "rad/s"})
    assert not any(e.kind == "units" for e in detect(ok))
    wrong = GyroStream(m.t_ns, np.degrees(m.omega_b), "deg.csv", "csv", meta={"gyro_unit": "rad/s"})
    units = [e for e in detect(wrong) if e.kind == "units"]
    assert len(units) == 1
    u = units[0].data
    assert u["suspected"] == "deg/s"
    p99 = float(np.quantile(np.linalg.norm(np.degrees(m.omega_b), axis=1), 0.99, method="inverted_cdf"))
    assert u["p99_abs_omega_rad_s"] == pytest.approx(p99, rel=1e-12)
    assert "look like deg/s" in units[0].detail


def test_rad_per_s_numbers_labelled_deg_per_s_are_too_small_for_the_tilt() -> None:
    m = sim.motion("coning", rate_hz=200.0, duration_s=20.0)
    # At rest but for rotation, the accelerometer reads gravity in body axes: a_b = R_ibᵀ · (0, 0, g).
    accel = so3.rotate(so3.quat_conjugate(m.quat_wxyz), np.array([0.0, 0.0, 9.80665]))
    ok = GyroStream(m.t_ns, m.omega_b, "ok.csv", "csv", accel=accel, meta={"gyro_unit": "deg/s"})
    assert not any(e.kind == "units" for e in detect(ok))
    # What a reader produces from rad/s numbers under a deg/s header: rates 57.3× too small.
    small = GyroStream(m.t_ns, m.omega_b * np.pi / 180, "small.csv", "csv", accel=accel, meta={"gyro_unit": "deg/s"})
    units = [e for e in detect(small) if e.kind == "units"]
    assert len(units) == 1
    assert units[0].data["suspected"] == "rad/s"
    assert units[0].data["test"] == "tilt"
    assert units[0].data["median_ratio"] < 0.2


# --- jitter and the summary ----------------------------------------------------------------------------


def test_jitter_stats_and_event_on_a_known_spacing() -> None:
    # 97 intervals of 10 ms, two of 7.5 ms, one of 30 ms: 3 % off the median.
    dt = np.array([10_000_000] * 97 + [7_500_000] * 2 + [30_000_000], dtype=np.int64)
    rng = np.random.default_rng(1)
    rng.shuffle(dt)
    t = np.concatenate([[0], np.cumsum(dt)])
    stats = jitter_stats(t)
    assert stats["intervals"] == 100
    assert stats["p50_ns"] == 10_000_000
    assert stats["off_median_fraction"] == pytest.approx(0.03)
    assert stats["mean_ns"] == pytest.approx((97 * 10 + 15 + 30) / 100 * 1e6)
    s = GyroStream(t, np.zeros((t.size, 3)), "j.csv", "csv")
    events = detect(s)
    assert kinds(events) == {"jitter": 1}  # 30 ms = 3 × median is jitter, not a gap
    assert events[0].data["p50_ns"] == 10_000_000


def test_summary_lines_list_the_largest_of_each_kind(clean: GyroStream) -> None:
    # Gaps of 11, 31, 21 and 6 intervals, in that order in time.
    keep = np.r_[0:100, 110:200, 230:300, 320:400, 405 : len(clean)]
    omega = clean.omega_b[keep].copy()
    omega[10] = np.nan
    s = with_samples(clean, clean.t_ns[keep], omega)
    _, events = repair(s)
    lines = summary_lines(events, limit=2, t0_ns=int(clean.t_ns[0]))
    assert lines[0].startswith("gap: 4 event(s), 0.69 s without samples (bridged)")
    assert "+1.990 s" in lines[1]
    assert "0.31 s" in lines[1]
    assert "+2.990 s" in lines[2]
    assert "0.21 s" in lines[2]
    assert lines[3] == "  … and 2 more"
    assert lines[4].startswith("nonfinite: 1 event(s) (dropped)")
    assert len(lines) == 6


def test_report_block_is_json_and_counts_match_events(clean: GyroStream) -> None:
    s, _ = _with_duplicates(clean)
    omega = s.omega_b.copy()
    omega[700] = np.nan
    s = with_samples(s, s.t_ns, omega)
    _, events = repair(s)
    block = json.loads(json.dumps(summarize(s, events).to_dict()))
    assert block["duplicates"] == 4
    assert block["nonfinite"] == 1
    assert {(r["kind"], r["action"], r["samples"]) for r in block["repairs"]} == {
        ("duplicate", "dropped", 4),
        ("nonfinite", "dropped", 1),
    }
    assert all(set(e.to_dict()) >= {"kind", "t0_ns", "t1_ns", "detail"} for e in events)


# --- split vs bridge through the pipeline ------------------------------------------------------------


def test_split_restarts_each_segment_from_the_reference(clean: GyroStream) -> None:
    keep = np.r_[0:300, 350:600, 650 : len(clean)]
    s = clean.replace(t_ns=clean.t_ns[keep], omega_b=clean.omega_b[keep])
    split = run(s, runs=["quat/exp/cubic"], policy=TimingPolicy(on_gap="split"))
    bridge = run(s, runs=["quat/exp/cubic"], policy=TimingPolicy(on_gap="bridge"))
    truth = clean.reference.quat_wxyz[keep]  # type: ignore[union-attr]
    q = split.runs[0].trajectory.quat_wxyz
    # Each segment starts at the truth; within a segment only the integrator's own error remains.
    for start in (0, 300, 550):
        assert float(so3.geodesic_angle(q[start], truth[start])) < 1e-12
    assert split.runs[0].result.drift.max_deg < 1e-4  # type: ignore[union-attr]
    # Bridging 0.5 s of coning with a cubic through the samples around the gap goes far off.
    assert bridge.runs[0].result.drift.max_deg > 1.0  # type: ignore[union-attr]
    assert [e.data["action"] for e in split.report.events if e.kind == "gap"] == ["split", "split"]
    assert split.report.stream.gaps == 2


def test_split_without_reference_holds_the_orientation_across_the_gap(clean: GyroStream) -> None:
    keep = np.r_[0:300, 350 : len(clean)]
    s = with_samples(clean, clean.t_ns[keep], clean.omega_b[keep])
    out = run(s, runs=["quat/exp/linear", "euler/rk4/linear"], policy=TimingPolicy(on_gap="split"))
    for r in out.runs:
        q = r.trajectory.quat_wxyz
        assert float(so3.geodesic_angle(q[300], q[299])) < 1e-9
        # The first segment is what integrating it alone gives.
        alone = integrate(
            s.replace(t_ns=s.t_ns[:300], omega_b=s.omega_b[:300]),
            method=r.trajectory.method,
            solver=r.trajectory.solver,
            omega=r.trajectory.omega_model,
        )
        np.testing.assert_array_equal(q[:300], alone.quat_wxyz)
        assert len(r.trajectory) == len(s)


def test_split_handles_a_lone_sample_between_two_gaps(clean: GyroStream) -> None:
    keep = np.r_[0:300, 350, 400 : len(clean)]
    s = with_samples(clean, clean.t_ns[keep], clean.omega_b[keep])
    out = run(s, runs=["matrix/rk4/linear"], policy=TimingPolicy(on_gap="split"))
    q = out.runs[0].trajectory.quat_wxyz
    assert len(q) == len(s)
    assert float(so3.geodesic_angle(q[300], q[299])) < 1e-9
    assert float(so3.geodesic_angle(q[301], q[300])) < 1e-9


def test_detect_finds_no_gap_in_a_shuffled_but_dense_stream() -> None:
    rng = np.random.default_rng(4)
    t = np.arange(200, dtype=np.int64) * 5_000_000
    perm = rng.permutation(200)
    stream = GyroStream(t_ns=t[perm], omega_b=np.zeros((200, 3)), source="shuffled", format="sim")
    kinds = [e.kind for e in detect(stream)]
    assert "gap" not in kinds
    assert "backwards" in kinds
    # A real hole in the clock is still a gap, reported at its raw index.
    t2 = np.concatenate([t[:100], t[100:] + 1_000_000_000])
    stream2 = GyroStream(t_ns=t2[perm], omega_b=np.zeros((200, 3)), source="shuffled", format="sim")
    (gap,) = [e for e in detect(stream2) if e.kind == "gap"]
    assert gap.t0_ns == t2[99]
    assert gap.t1_ns == t2[100]
    assert stream2.t_ns[gap.data["index"]] == t2[100]


@pytest.mark.parametrize("seed", range(6))
def test_the_shared_interval_statistics_are_the_median_and_jitter_taken_apart(seed: int) -> None:
    # Even and odd counts, repeats, steps back and a large epoch: one selection gives both.
    from imuprop.quality import intervals, jitter_stats, median_dt_ns

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 5000))
    steps = rng.integers(-3_000_000, 9_000_000, n - 1) if seed % 2 else rng.integers(4_990_000, 5_010_000, n - 1)
    t_ns = 1_700_000_000_000_000_000 + np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    got = intervals(t_ns)
    assert got.median_ns == median_dt_ns(t_ns)
    assert got.jitter == jitter_stats(t_ns)
    assert intervals(np.array([5, 5, 5], dtype=np.int64)) == (0, jitter_stats(np.array([5, 5, 5], dtype=np.int64)))


def test_the_quality_stage_draws_a_bar_that_ends_full(terminal: Terminal) -> None:
    from imuprop.quality import REPAIR_STEPS, prepare

    stream = sim.to_stream(sim.motion("coning", duration_s=5.0))
    for enabled in (True, False):
        terminal.clear()
        prepared = prepare(stream, progress=enabled)
        drawn = terminal.draws()
        if enabled:
            shares = [terminal.share(d) for d in drawn]
            assert all(d.startswith("checking the stream [") for d in drawn)
            assert len(shares) == REPAIR_STEPS + 2  # a draw a step, and the full bar at the end
            assert shares == sorted(shares)
            assert shares[-2:] == [100, 100]
        else:
            assert drawn == []
        assert prepared.summary.samples == len(stream)


def _saturation_runs_as_before(omega_b: np.ndarray, full_scale: float | None) -> list[tuple[int, int, int, float]]:
    # The earlier formulation, column by column of (N, 3), every axis's codes checked whole.
    from imuprop import quality as q

    mag = np.abs(omega_b)
    mag = np.where(np.isfinite(mag), mag, 0.0)
    out = []
    for axis in range(3):
        a = mag[:, axis]
        if full_scale is not None:
            level = full_scale
        else:
            level = float(a.max())
            spread = a[:: max(1, a.size // q.CODE_SAMPLE)]
            levels = np.unique(spread[spread > 0])
            step = None
            if levels.size >= q.CODE_MIN_LEVELS:
                step = float(np.min(np.diff(np.concatenate(([0.0], levels)))))
                codes = a / step
                step = step if float(np.max(np.abs(codes - np.round(codes)))) <= q.CODE_STEP_TOL else None
            found = q._axis_full_scale(np.ascontiguousarray(a), None)
            if found is None:
                continue
            level = found[0]
            if step is not None:
                code = round(level / step)
                assert (found[1] == "codes") == (
                    code >= 2 ** (q.CODE_MIN_BITS - 1) - 1 and ((code + 1) & code == 0 or code & (code - 1) == 0)
                )
        starts, stops = q._runs(a >= level * (1.0 - q.SATURATION_LEVEL_TOL))
        out += [(int(s), int(e), axis, level) for s, e in zip(starts, stops, strict=True)]
    return sorted(out)


@pytest.mark.parametrize("seed", range(8))
def test_saturation_runs_are_as_they_were_found_column_by_column(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 20_000
    w = rng.normal(0.0, 3.0, (n, 3))
    if seed % 4 == 1:  # 16-bit codes of ±8 rad/s, clipped
        step = 8.0 / 32767
        w = np.clip(np.round(w / step), -32767, 32767) * step
    elif seed % 4 == 2:  # clipped in floating point, held at the rail
        w = np.clip(w, -5.0, 5.0)
    if seed >= 4:
        w[rng.integers(0, n, 30), rng.integers(0, 3, 30)] = rng.choice([np.nan, np.inf, -np.inf], 30)
    full = 6.0 if seed == 3 else None
    got = [(r.start, r.stop, r.axis, r.level_rad_s) for r in saturation_runs(w, full)]
    assert got == _saturation_runs_as_before(w, full)
    if seed % 4 in (1, 2):
        assert got  # the clipped logs do saturate
