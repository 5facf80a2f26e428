"""What the kernels do as they integrate besides: checks, bias and the gimbal screen, block after block."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from conftest import IntegrateOptions

from imuprop import integrate, propagate, so3
from imuprop.errors import TimingError
from imuprop.gimbal import gimbal_intervals
from imuprop.kernels import euler as ke
from imuprop.model import GyroStream
from imuprop.simulate import motion, to_stream

# The module itself: the package's ``integrate`` attribute is the function.
gimbal = importlib.import_module("imuprop.gimbal")
COMBOS = [("quat", "exp", "cubic"), ("quat", "rk4", "linear"), ("matrix", "rk4", "cubic"), ("euler", "rk4", "cubic")]


@pytest.mark.parametrize("combo", [*COMBOS, ("quat", "exp", "zoh"), ("euler", "forward", "zoh")], ids="/".join)
def test_bad_samples_past_the_first_block_are_named(combo: tuple[str, str, str]) -> None:
    n = 3 * propagate.BLOCK + 17
    t = np.arange(n, dtype=np.int64) * 5_000_000
    w = np.full((n, 3), 0.1)
    method, solver, omega = combo
    kw: IntegrateOptions = {"method": method, "solver": solver, "omega": omega}
    w_bad = w.copy()
    w_bad[2 * propagate.BLOCK + 3, 2] = np.inf
    with pytest.raises(TimingError, match=rf"found \[0.1, 0.1, inf\] at sample {2 * propagate.BLOCK + 3}$"):
        integrate(GyroStream(t, w_bad, "log.csv", "csv"), **kw)
    # The zero-order hold never uses the last rate; it is still checked.
    w_last = w.copy()
    w_last[-1, 0] = np.nan
    with pytest.raises(TimingError, match=rf"at sample {n - 1}$"):
        integrate(GyroStream(t, w_last, "log.csv", "csv"), **kw)
    # A timestamp problem is named first, wherever the first non-finite rate is.
    t_bad = t.copy()
    t_bad[propagate.BLOCK + 1] = t_bad[propagate.BLOCK]
    w_bad[5] = np.nan
    with pytest.raises(TimingError, match=rf"t_ns\[{propagate.BLOCK + 1}\]={t_bad[propagate.BLOCK]} after"):
        integrate(GyroStream(t_bad, w_bad, "log.csv", "csv"), **kw)


@pytest.mark.parametrize("omega", ["delta", "coning"])
def test_a_repeated_stamp_in_increments_is_named_not_divided_by(omega: str) -> None:
    """The coning term divides by the previous step: a zero step is bad input, named, not a ZeroDivisionError."""
    n = 100
    t = np.arange(n, dtype=np.int64) * 5_000_000
    t[50] = t[49]
    dtheta = np.full((n, 3), 0.001)
    stream = GyroStream(t, dtheta / 0.005, "log.csv", "csv", dtheta_b=dtheta)
    with pytest.raises(TimingError, match=rf"t_ns\[50\]={t[49]} after {t[49]}$"):
        integrate(stream, method="quat", solver="exp", omega=omega)


@pytest.mark.parametrize("combo", COMBOS, ids="/".join)
def test_bias_subtracted_in_the_loop_is_the_subtraction(combo: tuple[str, str, str]) -> None:
    bias = np.array([0.0123, -0.0456, 0.00789])
    m = motion("euler-sine", duration_s=4.0, bias_rad_s=bias, jitter=0.2, seed=4, noise_rad_s=0.001)
    method, solver, omega = combo
    kw: IntegrateOptions = {"method": method, "solver": solver, "omega": omega, "initial": m.quat_wxyz[0]}
    with_bias: IntegrateOptions = {**kw, "bias": bias}
    inside = integrate(to_stream(m), **with_bias)
    before = integrate(GyroStream(m.t_ns, m.omega_b - bias, "sim", "sim"), **kw)
    np.testing.assert_array_equal(inside.quat_wxyz, before.quat_wxyz)
    for name in ("norm_error", "orthogonality_error", "det_error", "euler_rpy_rad"):
        a, b = getattr(inside, name), getattr(before, name)
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)


def _several_passes() -> GyroStream:
    """Pitch turning at 1.3 rad/s for 20 s: it crosses ±90° eight times, with noise."""
    m = motion("constant", duration_s=20.0, axis=(0.0, 1.0, 0.0), rate_rad_s=1.3, noise_rad_s=0.01, seed=2)
    return GyroStream(m.t_ns, m.omega_b, "passes.csv", "csv")


@pytest.mark.parametrize("method", ["quat", "matrix", "euler"])
def test_screened_events_are_the_events_of_the_whole_run(method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    stream = _several_passes()
    solver = "rk4" if method == "euler" else "exp"
    traj = integrate(stream, method=method, solver=solver, omega="cubic", gimbal_margin_deg=2.0)
    # Independently: pitch of every written sample, the Euler state itself for the Euler method.
    pitch = traj.euler_rpy_rad[:, 1] if traj.euler_rpy_rad is not None else so3.quat_to_euler_zyx(traj.quat_wxyz)[:, 1]
    whole = gimbal_intervals(pitch, stream.t_ns, 2.0)
    assert len(traj.events) >= 8
    assert [(e.t0_ns, e.t1_ns, e.data["samples"]) for e in traj.events] == [
        (e.t0_ns, e.t1_ns, e.data["samples"]) for e in whole
    ]
    for ours, full in zip(traj.events, whole, strict=True):
        assert ours.data["index0"] == full.data["index0"]
        assert ours.data["min_abs_cos_pitch"] == pytest.approx(full.data["min_abs_cos_pitch"], rel=1e-6, abs=1e-15)
    # More screened runs than the kernel records: found again over the whole output, same events.
    monkeypatch.setattr(gimbal, "MAX_SCREENED_RUNS", 1)
    again = integrate(stream, method=method, solver=solver, omega="cubic", gimbal_margin_deg=2.0)
    assert again.events == traj.events


@pytest.mark.parametrize("capacity", [0, 1, 3, 50])
def test_screen_rows_block_by_block_records_the_runs_of_the_whole(capacity: int) -> None:
    # Pitch ±90° at random samples, runs of 1..6 samples, some across block boundaries.
    rng = np.random.default_rng(7)
    near = np.zeros(400, dtype=bool)
    for start in rng.choice(400, 25, replace=False):
        near[start : start + rng.integers(1, 7)] = True
    pitch = np.where(near, np.pi / 2, 0.3)
    quat = so3.euler_zyx_to_quat(np.column_stack([np.zeros(400), pitch, np.zeros(400)]))
    runs = np.full((capacity, 2), -1, dtype=np.int64)
    in_run, n_runs = False, 0
    for k0 in range(0, 400, 37):
        rows = quat[k0 : k0 + 37]
        in_run, n_runs = propagate.screen_rows(rows, k0, 0.99, in_run=in_run, n_runs=n_runs, runs=runs)
        assert in_run == near[min(k0 + 36, 399)]
    # Independently: the maximal runs of consecutive True.
    edges = np.diff(np.concatenate([[0], near.astype(int), [0]]))
    expected = np.column_stack([np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1])
    assert n_runs == len(expected)
    np.testing.assert_array_equal(runs[: min(capacity, n_runs)], expected[:capacity])


@pytest.mark.parametrize("d", [0.0, 1e-9, -3e-4, 0.01, -0.05, 0.1249999, -0.125, 0.2, 1.5])
def test_angle_addition_steps_match_libm(d: float) -> None:
    # The reference in extended precision: angle + d rounded to float64 would lose d's last digits at 250 rad.
    assert np.finfo(np.longdouble).eps < 1e-18
    for angle in (0.3, -1.2, 1.5707963267948966, 3.0, 250.0):
        s, c = ke.sincos_step(math.sin(angle), math.cos(angle), angle, d)
        exact = np.longdouble(angle) + np.longdouble(d)
        tol = 4e-16 if abs(d) < 0.125 else 4e-14  # beyond, libm of the rounded sum
        assert abs(np.longdouble(s) - np.sin(exact)) < tol
        assert abs(np.longdouble(c) - np.cos(exact)) < tol
    sh, ch = math.sin(0.35), math.cos(0.35)
    assert ke.double_angle(sh, ch) == pytest.approx((math.sin(0.7), math.cos(0.7)), rel=0, abs=3e-16)
