"""Integrators against closed-form motions, scipy, and each other."""

from __future__ import annotations

from typing import TypedDict, Unpack

import numpy as np
import pytest
from conftest import IntegrateOptions
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from imuprop import integrate, so3
from imuprop.errors import ConfigError, TimingError
from imuprop.gimbal import departure_after_events, gimbal_intervals
from imuprop.model import GyroStream, Trajectory
from imuprop.options import VALID_COMBINATIONS, default_solver, parse_renormalize
from imuprop.simulate import SimulatedMotion, motion, to_stream

EXPECTED_ORDER = {"zoh": 1.0, "linear": 2.0, "cubic": 4.0}


class RunOptions(TypedDict, total=False):
    """The options of ``integrate`` besides those ``_run`` sets from the motion and the combination."""

    omega_frame: str
    bias: str | ArrayLike | None
    renormalize: str | int
    gimbal_margin_deg: float


def _run(m: SimulatedMotion, combo: tuple[str, str, str], **kw: Unpack[RunOptions]) -> Trajectory:
    method, solver, omega = combo
    return integrate(
        to_stream(m),
        method=method,
        solver=solver,
        omega=omega,
        initial=m.quat_wxyz[0],
        **kw,
    )


def _max_error(m: SimulatedMotion, combo: tuple[str, str, str], **kw: Unpack[RunOptions]) -> float:
    return float(so3.geodesic_angle(_run(m, combo, **kw).quat_wxyz, m.quat_wxyz).max())


# --- the invariant suite over every valid combination --------------------------------


def test_valid_combinations_are_every_sensible_one() -> None:
    # 27 combinations less euler/exp/* (3) and */forward/{linear,cubic} (6).
    assert len(VALID_COMBINATIONS) == 18
    assert ("euler", "exp", "linear") not in VALID_COMBINATIONS
    assert ("quat", "forward", "linear") not in VALID_COMBINATIONS
    assert {c[0] for c in VALID_COMBINATIONS} == {"quat", "matrix", "euler"}
    assert default_solver("euler") == "rk4"
    assert default_solver("quat") == "exp"


# Bounds from the error of each solver on a constant rate (ω h = 7.5 mrad per step, 2000 steps):
# exp is exact up to rounding; RK4's local error is (ωh)⁵/5!·c; forward Euler is first order.
CONSTANT_BOUND = {"exp": 1e-12, "rk4": 1e-9, "forward": 1e-2}


@pytest.mark.parametrize("combo", VALID_COMBINATIONS, ids="/".join)
def test_constant_rate_matches_closed_form(combo: tuple[str, str, str]) -> None:
    m = motion(
        "constant",
        rate_hz=200.0,
        duration_s=10.0,
        axis=(0.3, 0.2, 1.0),
        rate_rad_s=1.5,
        initial_rpy_deg=(10.0, -20.0, 30.0),
    )
    err = _max_error(m, combo)
    assert err <= CONSTANT_BOUND[combo[1]]
    if combo[1] == "forward":
        # Still first order: ten times the rate, about a tenth of the error (or less).
        fine = motion(
            "constant",
            rate_hz=2000.0,
            duration_s=10.0,
            axis=(0.3, 0.2, 1.0),
            rate_rad_s=1.5,
            initial_rpy_deg=(10.0, -20.0, 30.0),
        )
        assert _max_error(fine, combo) < err / 5


@pytest.mark.parametrize("name", ["coning", "euler-sine"])
@pytest.mark.parametrize(("solver", "omega"), [("rk4", "zoh"), ("rk4", "linear"), ("rk4", "cubic"), ("forward", "zoh")])
def test_three_methods_agree_as_dt_shrinks(name: str, solver: str, omega: str) -> None:
    spread = []
    for rate in (200.0, 1000.0):
        m = motion(name, rate_hz=rate, duration_s=5.0)
        runs = [_run(m, (method, solver, omega)).quat_wxyz for method in ("quat", "matrix", "euler")]
        spread.append(max(float(so3.geodesic_angle(a, b).max()) for a in runs for b in runs))
    if solver == "rk4":
        assert spread[1] <= 1e-9
        assert spread[1] < spread[0] / 100
    else:
        assert spread[1] < spread[0] / 3


@pytest.mark.parametrize("name", ["coning", "euler-sine"])
@pytest.mark.parametrize(
    "combo",
    [c for c in VALID_COMBINATIONS if c[1] != "forward"] + [c for c in VALID_COMBINATIONS if c[1] == "forward"],
    ids="/".join,
)
def test_observed_order_of_accuracy(name: str, combo: tuple[str, str, str]) -> None:
    errors = np.array([_max_error(motion(name, rate_hz=r, duration_s=5.0), combo) for r in (100.0, 200.0, 400.0)])
    orders = np.log2(errors[:-1] / errors[1:])
    expected = 1.0 if combo[1] == "forward" else EXPECTED_ORDER[combo[2]]
    np.testing.assert_allclose(orders, expected, atol=0.4)


def test_matrix_and_quaternion_are_the_same_rotation() -> None:
    for name in ("coning", "euler-sine"):
        m = motion(name, rate_hz=200.0, duration_s=10.0, jitter=0.2, seed=1)
        for omega in ("zoh", "linear", "cubic"):
            q = _run(m, ("quat", "exp", omega)).quat_wxyz
            r = _run(m, ("matrix", "exp", omega)).quat_wxyz
            assert so3.geodesic_angle(q, r).max() <= 1e-9
        # RK4 on q and on R are different discretisations; they meet at 1 kHz.
        fine = motion(name, rate_hz=1000.0, duration_s=5.0)
        for omega in ("zoh", "linear", "cubic"):
            q = _run(fine, ("quat", "rk4", omega)).quat_wxyz
            r = _run(fine, ("matrix", "rk4", omega)).quat_wxyz
            assert so3.geodesic_angle(q, r).max() <= 1e-9


# --- the accuracy figures -----------------------------------------------------


def test_constant_rate_matches_closed_form_after_1e5_steps() -> None:
    m = motion(
        "constant",
        rate_hz=1000.0,
        duration_s=100.0,
        axis=(1.0, -2.0, 0.5),
        rate_rad_s=1.3,
        initial_rpy_deg=(5.0, -10.0, 40.0),
    )
    assert len(m) == 100_001
    for method in ("quat", "matrix"):
        for omega in ("zoh", "linear", "cubic"):
            assert _max_error(m, (method, "exp", omega)) <= 1e-9


def test_coning_linear_exponential_is_second_order() -> None:
    e1 = _max_error(motion("coning", rate_hz=100.0), ("quat", "exp", "linear"))
    e2 = _max_error(motion("coning", rate_hz=200.0), ("quat", "exp", "linear"))
    assert 3.6 < e1 / e2 < 4.4
    assert _max_error(motion("coning", rate_hz=200.0), ("quat", "exp", "zoh")) > 10 * e2


def test_euler_sine_60s_200hz_best_scheme_within_1e_6_deg() -> None:
    m = motion("euler-sine", rate_hz=200.0, duration_s=60.0)
    assert abs(np.linalg.norm(m.omega_b, axis=1).max() - 7.1) < 0.01
    err_deg = {o: np.degrees(_max_error(m, ("quat", "exp", o))) for o in ("zoh", "linear", "cubic")}
    assert err_deg["cubic"] <= 1e-6
    assert err_deg["zoh"] > 1.0  # the zero-order hold that common libraries use is degrees off
    assert err_deg["zoh"] > 100 * err_deg["linear"] > 100 * 100 * err_deg["cubic"]
    assert np.degrees(_max_error(m, ("quat", "rk4", "cubic"))) <= 1e-6


def test_non_uniform_spacing_keeps_the_order() -> None:
    errors = [
        _max_error(motion("coning", rate_hz=r, duration_s=5.0, jitter=0.4, seed=5), ("quat", "exp", "cubic"))
        for r in (100.0, 200.0, 400.0)
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    np.testing.assert_allclose(orders, 4.0, atol=0.5)


def test_epoch_timestamps_change_nothing() -> None:
    a = motion("euler-sine", duration_s=5.0, jitter=0.3, seed=2)
    b = motion("euler-sine", duration_s=5.0, jitter=0.3, seed=2, t0_ns=1_400_000_000_000_000_000)
    for combo in (("quat", "exp", "cubic"), ("euler", "rk4", "cubic")):
        np.testing.assert_array_equal(_run(a, combo).quat_wxyz, _run(b, combo).quat_wxyz)


def test_bias_is_subtracted() -> None:
    bias = (0.01, -0.02, 0.05)
    m = motion("coning", duration_s=5.0, bias_rad_s=bias)
    assert _max_error(m, ("quat", "exp", "cubic")) > 0.1
    unbiased = _max_error(motion("coning", duration_s=5.0), ("quat", "exp", "cubic"))
    assert abs(_max_error(m, ("quat", "exp", "cubic"), bias=bias) - unbiased) < 1e-13


# --- independent implementations ------------------------------------------------------


def test_exponential_steps_match_scipy_composition() -> None:
    rng = np.random.default_rng(11)
    n = 400
    t_ns = np.cumsum(rng.integers(3_000_000, 7_000_000, n)).astype(np.int64)
    w = rng.normal(0.0, 2.0, (n, 3))
    stream = GyroStream(t_ns, w, "random.csv", "csv")
    h = np.diff(t_ns) * 1e-9
    a, b = w[:-1], w[1:]
    rotvecs = {
        "zoh": h[:, None] * a,
        "linear": 0.5 * h[:, None] * (a + b) + (h**2 / 12.0)[:, None] * np.cross(a, b),
    }
    q0 = so3.euler_zyx_to_quat(np.radians([20.0, -30.0, 100.0]))
    for omega, theta in rotvecs.items():
        r = Rotation.from_quat(so3.wxyz_to_xyzw(q0))
        expected = [r]
        for step in Rotation.from_rotvec(theta):
            r = r * step
            expected.append(r)
        exp_wxyz = so3.xyzw_to_wxyz(Rotation.concatenate(expected).as_quat())
        for method in ("quat", "matrix"):
            got = integrate(stream, method=method, solver="exp", omega=omega, initial=q0)
            assert so3.geodesic_angle(got.quat_wxyz, exp_wxyz).max() < 1e-12
        world = integrate(stream, method="quat", solver="exp", omega="zoh", omega_frame="world", initial=q0)
        if omega == "zoh":
            r = Rotation.from_quat(so3.wxyz_to_xyzw(q0))
            seq = [r]
            for step in Rotation.from_rotvec(theta):
                r = step * r
                seq.append(r)
            ref = so3.xyzw_to_wxyz(Rotation.concatenate(seq).as_quat())
            assert so3.geodesic_angle(world.quat_wxyz, ref).max() < 1e-12


def test_euler_angles_of_the_euler_run_match_scipy() -> None:
    m = motion("euler-sine", duration_s=5.0)
    traj = _run(m, ("euler", "rk4", "cubic"))
    assert traj.euler_rpy_rad is not None
    zyx = Rotation.from_quat(so3.wxyz_to_xyzw(traj.quat_wxyz)).as_euler("ZYX")
    np.testing.assert_allclose(traj.euler_rpy_rad[:, 1], zyx[:, 1], atol=1e-12)
    wrap = np.angle(np.exp(1j * (traj.euler_rpy_rad[:, [0, 2]] - zyx[:, [2, 0]])))
    assert np.abs(wrap).max() < 1e-12


# --- world-frame rates ----------------------------------------------------------------


@pytest.mark.parametrize(
    "combo", [("quat", "exp", "cubic"), ("matrix", "exp", "linear"), ("euler", "rk4", "cubic")], ids="/".join
)
def test_world_frame_rates(combo: tuple[str, str, str]) -> None:
    m = motion("euler-sine", duration_s=10.0, frame="world")
    right = _max_error(m, combo, omega_frame="world")
    wrong = _max_error(m, combo)
    assert right < 1e-4
    assert np.degrees(wrong) > 10.0
    if combo[2] == "cubic":
        assert np.degrees(right) < 1e-6


# --- numerical drift and the renormalisation policy -----------------------------------


def test_forward_euler_norm_growth_has_its_closed_form() -> None:
    # For a constant rate, each forward step multiplies ‖q‖ by √(1 + (ωh/2)²) and det R by 1 + (ωh)².
    rate, hz, n_steps = 2.0, 100.0, 1000
    m = motion("constant", rate_hz=hz, duration_s=n_steps / hz, axis=(0.0, 1.0, 1.0), rate_rad_s=rate)
    wh = rate / hz
    k = np.arange(n_steps + 1)
    q = _run(m, ("quat", "forward", "zoh"), renormalize="never")
    assert q.norm_error is not None
    np.testing.assert_allclose(q.norm_error, (1 + (wh / 2) ** 2) ** (k / 2) - 1, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(q.quat_wxyz, axis=1) - 1, q.norm_error, atol=1e-14)
    r = _run(m, ("matrix", "forward", "zoh"), renormalize="never")
    assert r.det_error is not None
    assert r.orthogonality_error is not None
    grow = (1 + wh**2) ** k - 1
    np.testing.assert_allclose(r.det_error, grow, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(r.orthogonality_error, np.sqrt(2) * grow, rtol=1e-9, atol=1e-15)
    every = _run(m, ("matrix", "forward", "zoh"))
    assert every.orthogonality_error is not None
    assert every.orthogonality_error.max() < 2 * wh**2
    # Every N steps: the norm error restarts after each re-normalisation.
    n = 7
    saw = _run(m, ("quat", "forward", "zoh"), renormalize=str(n))
    assert saw.norm_error is not None
    since = (k[1:] - 1) % n + 1
    np.testing.assert_allclose(saw.norm_error[1:], (1 + (wh / 2) ** 2) ** (since / 2) - 1, rtol=1e-8)
    assert saw.renormalize == str(n)


def test_renormalisation_does_not_change_the_exp_rotation() -> None:
    m = motion("coning", duration_s=10.0)
    never = _run(m, ("quat", "exp", "cubic"), renormalize="never")
    every = _run(m, ("quat", "exp", "cubic"))
    assert never.norm_error is not None
    assert every.norm_error is not None
    assert np.abs(every.norm_error).max() < 1e-15
    assert np.abs(never.norm_error).max() < 1e-12
    assert so3.geodesic_angle(never.quat_wxyz, every.quat_wxyz).max() < 1e-13
    rk4 = _run(m, ("quat", "rk4", "linear"), renormalize="never")
    assert rk4.norm_error is not None
    assert np.abs(rk4.norm_error[-1]) > 0


def test_trajectory_fields_per_method() -> None:
    m = motion("coning", duration_s=1.0)
    q = _run(m, ("quat", "exp", "linear"))
    assert q.norm_error is not None
    assert q.orthogonality_error is None
    assert q.euler_rpy_rad is None
    r = _run(m, ("matrix", "rk4", "cubic"))
    assert r.orthogonality_error is not None
    assert r.det_error is not None
    assert r.norm_error is None
    e = _run(m, ("euler", "forward", "zoh"), omega_frame="body")
    assert e.euler_rpy_rad is not None
    assert e.norm_error is None
    assert (e.method, e.solver, e.omega_model, e.omega_frame) == ("euler", "forward", "zoh", "body")
    assert e.samples_per_s > 0
    assert parse_renormalize("every") == 1
    assert parse_renormalize("never") == 0
    assert parse_renormalize("25") == 25


# --- gimbal lock ------------------------------------------------------------------------


def test_gimbal_pass() -> None:
    m = motion("gimbal-pass", rate_hz=200.0, duration_s=9.0)
    t_cross = m.params["t_cross_ns"]
    runs = {c: _run(m, c) for c in (("quat", "exp", "cubic"), ("matrix", "exp", "cubic"), ("euler", "rk4", "cubic"))}
    for combo, traj in runs.items():
        assert len(traj.events) == 1, combo
        event = traj.events[0]
        assert event.kind == "gimbal_lock"
        assert event.t0_ns <= t_cross <= event.t1_ns
        assert event.data["min_abs_cos_pitch"] < np.sin(np.radians(1.0))
        assert "action" in event.data
    for combo in (("quat", "exp", "cubic"), ("matrix", "exp", "cubic")):
        assert np.degrees(so3.geodesic_angle(runs[combo].quat_wxyz, m.quat_wxyz).max()) <= 1e-6
    euler = runs[("euler", "rk4", "cubic")]
    assert np.all(np.isfinite(euler.quat_wxyz))
    assert euler.euler_rpy_rad is not None
    assert np.degrees(euler.euler_rpy_rad[:, 1]).max() > 150.0  # it kept going through 90°
    (dep,) = departure_after_events(euler, runs[("quat", "exp", "cubic")])
    assert dep["before_deg"] < 1e-6
    assert dep["jump_deg"] > 1e-3  # the singular step throws it off, and it stays off
    assert dep["end_deg"] > 1e-3
    assert dep["max_after_deg"] >= dep["after_deg"]


def test_gimbal_intervals_bounds_and_margin() -> None:
    t = np.arange(0, 1000, dtype=np.int64) * 1_000_000
    pitch = np.radians(np.concatenate([np.linspace(0, 100, 500), np.linspace(100, -100, 500)]))
    events = gimbal_intervals(pitch, t, 1.0)
    assert len(events) == 3  # up through +90°, back down through +90°, down through −90°
    near = np.abs(np.cos(pitch)) < np.sin(np.radians(1.0))
    idx = np.flatnonzero(near)
    assert events[0].t0_ns == t[idx[0]]
    assert events[2].t1_ns == t[idx[-1]]
    assert events[0].t1_ns < events[1].t0_ns < events[1].t1_ns < events[2].t0_ns
    assert all(e.data["min_abs_cos_pitch"] < np.sin(np.radians(1.0)) for e in events)
    assert len(gimbal_intervals(pitch, t, 0.01)) < 3
    assert gimbal_intervals(np.zeros(5), t[:5], 1.0) == []
    with pytest.raises(ConfigError):
        gimbal_intervals(pitch, t, 0.0)


def test_departure_needs_the_same_samples() -> None:
    a = _run(motion("gimbal-pass", duration_s=9.0), ("euler", "rk4", "linear"))
    b = _run(motion("gimbal-pass", duration_s=8.0), ("quat", "exp", "linear"))
    with pytest.raises(ConfigError):
        departure_after_events(a, b)


# --- errors -----------------------------------------------------------------------------


def test_bad_options() -> None:
    s = to_stream(motion("constant", duration_s=1.0))
    bad: list[IntegrateOptions] = [
        {"method": "spin"},
        {"solver": "leapfrog"},
        {"omega": "spline"},
        {"omega_frame": "up"},
        {"method": "euler", "solver": "exp"},
        {"solver": "forward", "omega": "cubic"},
        {"renormalize": "sometimes"},
        {"renormalize": "0"},
        {"initial": (0, 0, 0, 0)},
        {"bias": (1, 2)},
    ]
    for kw in bad:
        with pytest.raises(ConfigError):
            integrate(s, **kw)
    with pytest.raises(ConfigError, match="euler"):
        integrate(s, method="euler", solver="exp")


def test_unordered_or_nonfinite_input_names_the_sample() -> None:
    t = np.arange(10, dtype=np.int64) * 1000
    w = np.zeros((10, 3))
    t_bad = t.copy()
    t_bad[6] = t_bad[5]
    with pytest.raises(TimingError, match=r"t_ns\[6\]"):
        integrate(GyroStream(t_bad, w, "log.csv", "csv"))
    w_bad = w.copy()
    w_bad[4, 1] = np.nan
    with pytest.raises(TimingError, match="sample 4"):
        integrate(GyroStream(t, w_bad, "log.csv", "csv"))
    with pytest.raises(TimingError, match="at least 2"):
        integrate(GyroStream(t[:1], w[:1], "log.csv", "csv"))


def test_short_streams_fall_back_below_four_samples() -> None:
    m = motion("constant", rate_hz=10.0, duration_s=0.2)
    assert len(m) == 3
    assert _max_error(m, ("quat", "exp", "cubic")) < 1e-14


def test_cubic_uses_the_first_order_hold_across_gaps() -> None:
    m = motion("coning", rate_hz=200.0, duration_s=4.0, noise_rad_s=0.003, seed=1)
    keep = np.ones(len(m), dtype=bool)
    keep[300:400] = False  # a 0.5 s hole: samples 299 and 400 become neighbours
    stream = GyroStream(m.t_ns[keep], m.omega_b[keep], "gappy.csv", "csv")
    lin = integrate(stream, omega="linear").quat_wxyz
    cub = integrate(stream, omega="cubic").quat_wxyz

    def step(q: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        return so3.quat_multiply(so3.quat_conjugate(q[k]), q[k + 1])

    # The gap interval (k = 299) and its neighbours, whose node sets straddle it, are linear.
    for k in (298, 299, 300):
        assert so3.geodesic_angle(step(lin, k), step(cub, k)) < 1e-15
    # Elsewhere the cubic is used.
    assert so3.geodesic_angle(step(lin, 100), step(cub, 100)) > 1e-9


def test_integrate_takes_the_command_line_words_for_initial_and_bias() -> None:
    from imuprop.errors import ConfigError
    from imuprop.simulate import motion, to_stream

    stream = to_stream(motion("constant", rate_hz=100.0, duration_s=1.0, bias_rad_s=(0.1, 0.0, 0.0)))
    by_text = integrate(stream, initial="10,0,0", bias="0.1,0,0")
    q0 = so3.euler_zyx_to_quat(np.radians([10.0, 0.0, 0.0]))
    by_value = integrate(stream, initial=q0, bias=np.array([0.1, 0.0, 0.0]))
    np.testing.assert_array_equal(by_text.quat_wxyz, by_value.quat_wxyz)
    assert np.array_equal(integrate(stream, initial="identity").quat_wxyz, integrate(stream).quat_wxyz)
    with pytest.raises(ConfigError, match="static"):
        integrate(stream, bias="static")
    with pytest.raises(ConfigError, match="initial"):
        integrate(stream, initial="sideways")
