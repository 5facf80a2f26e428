"""Drift metrics: the tilt/heading split against scipy, drift summaries in closed form."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from imuprop import metrics, so3
from imuprop.errors import ReferenceDataError
from imuprop.gimbal import gimbal_departures
from imuprop.metrics import (
    accuracy_rank,
    attitude_error,
    drift,
    most_accurate,
    numerical_drift,
)
from imuprop.model import Event, Trajectory

Z = np.array([0.0, 0.0, 1.0])


def _wxyz(r: Rotation) -> NDArray[np.float64]:
    return so3.xyzw_to_wxyz(r.as_quat())


@pytest.mark.parametrize("n", [50, 2 * so3.BLOCK_ROWS + 5], ids=["short", "blocks"])
def test_pure_heading_error_has_no_tilt(n: int) -> None:
    ref = Rotation.random(n, random_state=1)
    psi = np.linspace(-3.0, 3.0, n)
    est = Rotation.from_rotvec(psi[:, None] * Z) * ref  # turned about the world vertical
    err = attitude_error(_wxyz(est), _wxyz(ref))
    np.testing.assert_allclose(err.heading_rad, psi, atol=1e-12)
    np.testing.assert_allclose(err.tilt_rad, 0.0, atol=1e-12)
    np.testing.assert_allclose(err.total_rad, np.abs(psi), atol=1e-12)


def test_heading_is_wrapped_to_a_half_turn_either_way() -> None:
    ref = Rotation.random(6, random_state=4)
    psi = np.array([np.pi - 1e-9, -(np.pi - 1e-9), 3.5, -3.5, 6.0, -6.0])
    est = Rotation.from_rotvec(psi[:, None] * Z) * ref
    err = attitude_error(_wxyz(est), _wxyz(ref))
    wrapped = (psi + np.pi) % (2 * np.pi) - np.pi
    np.testing.assert_allclose(err.heading_rad, wrapped, atol=1e-9)
    np.testing.assert_allclose(err.total_rad, np.abs(wrapped), atol=1e-9)
    assert np.all(np.abs(err.heading_rad) <= np.pi)


def test_one_orientation_against_many_broadcasts() -> None:
    ref = Rotation.random(30, random_state=5)
    est = Rotation.from_rotvec([0.2, -0.1, 0.4])
    many = attitude_error(_wxyz(est), _wxyz(ref))
    one_by_one = [attitude_error(_wxyz(est), _wxyz(r)) for r in ref]
    assert many.total_rad.shape == (30,)
    np.testing.assert_array_equal(many.heading_rad, [e.heading_rad for e in one_by_one])
    np.testing.assert_array_equal(many.tilt_rad, [e.tilt_rad for e in one_by_one])


def test_body_roll_of_a_level_orientation_is_pure_tilt() -> None:
    yaw = np.linspace(-3.0, 3.0, 40)
    ref = Rotation.from_euler("z", yaw[:, None])
    roll = np.linspace(-1.5, 1.5, 40)
    est = ref * Rotation.from_euler("x", roll[:, None])  # rolled in the body frame
    err = attitude_error(_wxyz(est), _wxyz(ref))
    np.testing.assert_allclose(err.tilt_rad, np.abs(roll), atol=1e-12)
    np.testing.assert_allclose(err.heading_rad, 0.0, atol=1e-12)


def test_split_matches_an_independent_swing_twist_with_scipy() -> None:
    rng = np.random.default_rng(7)
    ref = Rotation.random(200, random_state=2)
    # Errors up to ~100°, the range drift really reaches.
    delta = Rotation.from_rotvec(rng.normal(size=(200, 3)) * 0.6)
    est = delta * ref
    err = attitude_error(_wxyz(est), _wxyz(ref))

    # total: the magnitude of R_ref⁻¹ R_est
    np.testing.assert_allclose(err.total_rad, (ref.inv() * est).magnitude(), atol=1e-12)
    # tilt: the angle between the world vertical seen in the body by each
    z_est = est.inv().apply(Z)
    z_ref = ref.inv().apply(Z)
    tilt = np.arccos(np.clip(np.sum(z_est * z_ref, axis=1), -1.0, 1.0))
    np.testing.assert_allclose(err.tilt_rad, tilt, atol=1e-7)
    # heading: δ with its minimal swing taking z to δz removed is a rotation about z
    dz = delta.apply(Z)
    axis = np.cross(Z, dz)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    swing = Rotation.from_rotvec(axis * np.arccos(np.clip(dz[:, 2], -1, 1))[:, None])
    twist = (swing.inv() * delta).as_rotvec()
    np.testing.assert_allclose(twist[:, :2], 0.0, atol=1e-9)
    np.testing.assert_allclose(err.heading_rad, twist[:, 2], atol=1e-9)
    # and the identity cos(total/2) = cos(tilt/2)·cos(heading/2)
    np.testing.assert_allclose(
        np.cos(err.total_rad / 2), np.cos(err.tilt_rad / 2) * np.cos(err.heading_rad / 2), atol=1e-12
    )


def test_error_ignores_quaternion_sign_and_scale() -> None:
    ref = Rotation.random(20, random_state=3)
    est = Rotation.from_rotvec([0.1, -0.2, 0.3]) * ref
    q = _wxyz(est)
    base = attitude_error(q, _wxyz(ref))
    scaled = attitude_error(-1.001 * q, _wxyz(ref))
    for a, b in zip(
        (base.total_rad, base.tilt_rad, base.heading_rad),
        (scaled.total_rad, scaled.tilt_rad, scaled.heading_rad),
        strict=True,
    ):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_drift_of_a_linearly_growing_heading_error() -> None:
    # ψ(t) = r·t over 0..30 s sampled at 10 Hz, NaN (no reference) for the last 5 samples.
    rate = np.radians(2.0)  # rad/s
    t_ns = np.arange(0, 306, dtype=np.int64) * 100_000_000
    ref = np.tile([1.0, 0.0, 0.0, 0.0], (t_ns.size, 1))
    ref[301:] = np.nan
    psi = rate * t_ns * 1e-9
    est = so3.quat_exp(psi[:, None] * Z)
    d = drift(attitude_error(est, ref), t_ns, "reference")
    counted = np.degrees(psi[:301])
    assert d.against == "reference"
    assert d.final_deg == pytest.approx(60.0)
    assert d.max_deg == pytest.approx(60.0)
    assert d.rms_deg == pytest.approx(np.sqrt(np.mean(counted**2)))
    assert d.rate_deg_per_min == pytest.approx(120.0)  # 60° in 30 s
    assert d.heading["final_deg"] == pytest.approx(60.0)
    assert d.tilt["max_deg"] == pytest.approx(0.0, abs=1e-9)
    assert d.samples == 301
    assert d.duration_s == pytest.approx(30.0)
    # a clockwise drift keeps its sign in the heading's final value only
    d_neg = drift(attitude_error(so3.quat_conjugate(est), ref), t_ns, "reference")
    assert d_neg.heading["final_deg"] == pytest.approx(-60.0)
    assert d_neg.heading["max_deg"] == pytest.approx(60.0)
    assert d_neg.final_deg == pytest.approx(60.0)


def test_drift_without_overlap_is_a_reference_error() -> None:
    t_ns = np.arange(3, dtype=np.int64)
    nan = np.full((3, 4), np.nan)
    with pytest.raises(ReferenceDataError, match="overlapping"):
        drift(attitude_error(nan, nan), t_ns, "reference")


def test_most_accurate_prefers_the_higher_order_formulation() -> None:
    def traj(label: str) -> Trajectory:
        m, s, o = label.split("/")
        return Trajectory(np.arange(2, dtype=np.int64), np.tile([1.0, 0, 0, 0], (2, 1)), m, s, o)

    runs = [traj("euler/rk4/cubic"), traj("matrix/exp/linear"), traj("quat/exp/cubic"), traj("matrix/rk4/cubic")]
    assert runs[most_accurate(runs)].label == "quat/exp/cubic"
    assert accuracy_rank("quat", "forward", "cubic") < accuracy_rank("euler", "rk4", "cubic")
    assert accuracy_rank("quat", "exp", "zoh") < accuracy_rank("euler", "rk4", "linear")
    # first of equals
    assert most_accurate([traj("quat/exp/linear"), traj("quat/rk4/linear")]) == 0


def test_numerical_drift_reports_what_the_state_has() -> None:
    t = np.arange(3, dtype=np.int64)
    q = np.tile([1.0, 0, 0, 0], (3, 1))
    quat = Trajectory(t, q, "quat", "exp", "linear", norm_error=np.array([0.0, -3e-9, 1e-9]))
    assert numerical_drift(quat) == {"max_norm_error": pytest.approx(3e-9), "max_orthogonality_error": None}
    euler = Trajectory(t, q, "euler", "rk4", "linear")
    assert numerical_drift(euler) == {"max_norm_error": None, "max_orthogonality_error": None}


def test_gimbal_departures_measure_the_jump_across_each_event() -> None:
    t_ns = np.arange(100, dtype=np.int64) * 10
    base = np.tile([1.0, 0.0, 0.0, 0.0], (100, 1))
    # The Euler run is 0.1° off before the first event, 5° after it, 7° after the second.
    angle = np.where(t_ns < 300, 0.1, np.where(t_ns < 700, 5.0, 7.0))
    angle[50:60] = 9.0  # worst between the two events
    est = so3.quat_exp(np.radians(angle)[:, None] * np.array([1.0, 0.0, 0.0]))
    events = (
        Event("gimbal_lock", 250, 290, "pitch within 1° of 90°"),
        Event("gimbal_lock", 650, 690, "pitch within 1° of -90°", {"pitch_deg": -89.5}),
        Event("gap", 800, 810, "not a singularity"),
    )
    euler = Trajectory(t_ns, est, "euler", "rk4", "cubic", events=events)
    quat = Trajectory(t_ns, base, "quat", "exp", "cubic")
    out = gimbal_departures(euler, quat)
    assert [e.kind for e in out] == ["gimbal_lock", "gimbal_lock", "gap"]
    first, second = out[0].data, out[1].data
    assert first["against"] == "quat/exp/cubic"
    assert first["before_deg"] == pytest.approx(0.1)
    assert first["after_deg"] == pytest.approx(5.0)
    assert first["jump_deg"] == pytest.approx(4.9)
    assert first["max_after_deg"] == pytest.approx(9.0)
    assert second["before_deg"] == pytest.approx(5.0)
    assert second["after_deg"] == pytest.approx(7.0)
    assert second["max_after_deg"] == pytest.approx(7.0)
    assert second["end_deg"] == pytest.approx(7.0)
    assert second["pitch_deg"] == -89.5  # the integrator's own data is kept
    assert out[2] == events[2]


def test_a_gaps_cost_is_the_errors_jump_across_it() -> None:
    t_ns = np.array([0, 10, 20, 500, 510, 520, 900, 910], dtype=np.int64)
    err = np.radians([0.0, 0.1, 0.2, 3.2, 3.3, np.nan, 5.0, 5.5])
    # Across 20 → 500: +3.0°; across 520 → 900 the error is unknown before it: not counted.
    assert metrics.gap_cost_deg(err, t_ns, [(20, 500), (520, 900)]) == pytest.approx(3.0, abs=1e-12)
    assert metrics.gap_cost_deg(err, t_ns, [(0, 10), (20, 500)]) == pytest.approx(3.1, abs=1e-12)
    # A gap outside the run's samples (cut by the alignment), or none at all: no figure.
    assert metrics.gap_cost_deg(err, t_ns, [(1000, 2000), (15, 25)]) is None
    assert metrics.gap_cost_deg(err, t_ns, []) is None
    # Through drift(): the block carries it.
    error = metrics.AttitudeError(err, err, err)
    assert metrics.drift(error, t_ns, "reference", [(20, 500)]).gaps_deg == pytest.approx(3.0, abs=1e-12)
    assert metrics.drift(error, t_ns, "reference").gaps_deg is None


@pytest.mark.parametrize("with_reference", [True, False], ids=["reference", "most accurate run"])
def test_runs_scored_on_threads_are_scored_as_on_one_in_their_order(
    with_reference: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    import threading

    n = 3 * so3.BLOCK_ROWS + 11
    rng = np.random.default_rng(5)
    t = np.arange(n, dtype=np.int64) * 5_000_000
    truth = _wxyz(Rotation.from_rotvec(np.cumsum(rng.normal(0, 1e-3, (n, 3)), axis=0)))
    labels = ["euler/rk4/cubic", "quat/exp/cubic", "matrix/rk4/linear", "quat/exp/zoh", "matrix/exp/cubic"]
    runs = []
    for k, label in enumerate(labels):
        noisy = _wxyz(
            Rotation.from_quat(so3.wxyz_to_xyzw(truth)) * Rotation.from_rotvec(rng.normal(0, 1e-4 * k, (n, 3)))
        )
        m, s, o = label.split("/")
        runs.append(Trajectory(t, noisy, m, s, o, norm_error=rng.normal(0, 1e-15, n) if m == "quat" else None))
    reference = truth if with_reference else None
    seen: set[str] = set()
    score_run = metrics._score_run

    def recorded(*args: object, **kw: object) -> metrics.RunOutput:
        seen.add(threading.current_thread().name)
        return score_run(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(metrics, "_score_run", recorded)
    monkeypatch.setattr(metrics, "threads", lambda: 2)
    on_two = metrics.score(runs, reference)
    assert any(name.startswith("imuprop-metrics") for name in seen)
    monkeypatch.setattr(metrics, "threads", lambda: 1)
    on_one = metrics.score(runs, reference)
    assert (on_two.against, on_two.yardstick, on_two.note) == (on_one.against, on_one.yardstick, on_one.note)
    assert [r.result.label for r in on_two.runs] == labels
    for a, b in zip(on_two.runs, on_one.runs, strict=True):
        assert a.result == b.result
        np.testing.assert_array_equal(a.error_deg, b.error_deg)


def test_a_scorings_summaries_are_its_runs_and_follow_them() -> None:
    """``results`` are the runs' summaries, after a ``dataclasses.replace`` of the runs too; or given, without runs."""
    import dataclasses

    n = 200
    t = np.arange(n, dtype=np.int64) * 5_000_000
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    runs = [Trajectory(t, q, "quat", "exp", o, norm_error=np.zeros(n)) for o in ("zoh", "cubic")]
    scoring = metrics.score(runs, None)
    assert scoring.results == tuple(o.result for o in scoring.runs)
    marked = tuple(dataclasses.replace(o, result=dataclasses.replace(o.result, yardstick=True)) for o in scoring.runs)
    after = dataclasses.replace(scoring, runs=marked)
    assert [r.yardstick for r in after.results] == [True, True]
    summaries = metrics.Scoring((), scoring.against, results=scoring.results)
    assert summaries.results == scoring.results
