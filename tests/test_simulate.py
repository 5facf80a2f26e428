"""Simulated motions: the analytic rates really are the derivative of the analytic truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from imuprop import integrate, so3
from imuprop.bias import static_bias
from imuprop.errors import ConfigError
from imuprop.model import GyroStream, OrientationSeries, mean_rates
from imuprop.simulate import DEFAULT_RAMP_S, MOTIONS, motion, time_warp, to_stream
from imuprop.simulate.logs import write_log


def _midpoint_rates(t_ns: NDArray[np.int64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector of each interval divided by its length: ≈ ω at the midpoint (error O(h²))."""
    d = so3.quat_log(so3.quat_multiply(so3.quat_conjugate(q[:-1]), q[1:]))
    return d / (np.diff(t_ns) * 1e-9)[:, None]


@pytest.mark.parametrize("name", sorted(set(MOTIONS) - {"still"}))
def test_rates_are_the_derivative_of_the_truth(name: str) -> None:
    # At 20 kHz the finite difference of the truth matches the mean of the end rates to O(h²).
    m = motion(name, rate_hz=20_000.0, duration_s=6.0)
    fd = _midpoint_rates(m.t_ns, m.quat_wxyz)
    mean = 0.5 * (m.omega_b[:-1] + m.omega_b[1:])
    scale = max(1.0, float(np.abs(m.omega_b).max()))
    assert np.abs(fd - mean).max() < 1e-5 * scale**2
    assert np.abs(m.omega_b).max() > 0.1


def test_constant_closed_form_and_scipy() -> None:
    m = motion(
        "constant", rate_hz=100.0, duration_s=2.0, axis=(1.0, 2.0, 2.0), rate_rad_s=0.3, initial_rpy_deg=(10, 20, 30)
    )
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    np.testing.assert_allclose(m.omega_b, np.broadcast_to(0.3 * axis, m.omega_b.shape), atol=1e-15)
    tau = (m.t_ns - m.t_ns[0]) * 1e-9
    truth = Rotation.from_euler("ZYX", [30, 20, 10], degrees=True) * Rotation.from_rotvec(tau[:, None] * 0.3 * axis)
    ours = Rotation.from_quat(so3.wxyz_to_xyzw(m.quat_wxyz))
    assert (ours.inv() * truth).magnitude().max() < 1e-14


def test_coning_is_the_textbook_motion() -> None:
    # q = (cos β/2, sin β/2·cos Ωt, sin β/2·sin Ωt, 0): |ω_b| = 2Ω·sin(β/2), ω_z = −2Ω·sin²(β/2).
    beta, big_omega = np.radians(10.0), 2.0 * np.pi
    m = motion("coning", rate_hz=200.0, duration_s=3.0, half_angle_deg=10.0, coning_rate_rad_s=big_omega)
    np.testing.assert_allclose(np.linalg.norm(m.omega_b, axis=1), 2 * big_omega * np.sin(beta / 2), rtol=1e-12)
    np.testing.assert_allclose(m.omega_b[:, 2], -2 * big_omega * np.sin(beta / 2) ** 2, rtol=1e-12)
    tilt = np.degrees(np.arccos(so3.rotate(m.quat_wxyz, np.array([0.0, 0.0, 1.0]))[:, 2]))
    np.testing.assert_allclose(tilt, 10.0, atol=1e-9)


def test_euler_sine_default_is_the_documented_motion() -> None:
    m = motion("euler-sine", duration_s=60.0)
    assert len(m) == 12_001
    assert np.all(np.diff(m.t_ns) == 5_000_000)
    assert abs(np.linalg.norm(m.omega_b, axis=1).max() - 7.1) < 0.05
    np.testing.assert_allclose(m.quat_wxyz[0], [1, 0, 0, 0], atol=1e-15)


def test_gimbal_pass_crosses_at_the_stored_time() -> None:
    m = motion("gimbal-pass", rate_hz=1000.0, duration_s=9.0, still_s=0.5)
    pitch = np.degrees(so3.quat_to_euler_zyx(m.quat_wxyz)[:, 1])
    i = int(np.argmax(pitch))
    assert pitch[i] > 89.9
    assert abs(int(m.t_ns[i]) - m.params["t_cross_ns"]) <= 1_000_000
    assert m.params["t_cross_ns"] == 5_000_000_000


def test_common_parameters() -> None:
    bias = (0.01, -0.02, 0.03)
    m = motion("coning", rate_hz=100.0, duration_s=4.0, still_s=1.0, bias_rad_s=bias, jitter=0.3, seed=7, t0_ns=10**18)
    t = m.t_ns
    assert t[0] == 10**18
    assert t.dtype == np.int64
    dt = np.diff(t)
    assert dt.min() >= 7_000_000
    assert dt.max() <= 13_000_000
    assert len(np.unique(dt)) > 50
    still = (t - t[0]) < 1_000_000_000
    np.testing.assert_allclose(m.omega_b[still], np.broadcast_to(bias, (int(still.sum()), 3)), atol=1e-15)
    assert np.all(so3.geodesic_angle(m.quat_wxyz[still], m.quat_wxyz[0]) == 0.0)
    again = motion(
        "coning", rate_hz=100.0, duration_s=4.0, still_s=1.0, bias_rad_s=bias, jitter=0.3, seed=7, t0_ns=10**18
    )
    np.testing.assert_array_equal(again.t_ns, t)
    other = motion("coning", rate_hz=100.0, duration_s=4.0, jitter=0.3, seed=8)
    assert not np.array_equal(other.t_ns - other.t_ns[0], t - t[0])


def test_noise_is_seeded_and_sized() -> None:
    m = motion("still", rate_hz=1000.0, duration_s=20.0, noise_rad_s=0.01, seed=3)
    assert abs(m.omega_b.std() - 0.01) < 3e-4
    np.testing.assert_array_equal(
        motion("still", rate_hz=1000.0, duration_s=20.0, noise_rad_s=0.01, seed=3).omega_b, m.omega_b
    )


def test_world_frame_rates_are_rotated_body_rates() -> None:
    body = motion("euler-sine", duration_s=5.0)
    world = motion("euler-sine", duration_s=5.0, frame="world")
    assert world.omega_frame == "world"
    np.testing.assert_allclose(world.omega_b, so3.rotate(body.quat_wxyz, body.omega_b), atol=1e-13)
    assert np.abs(world.omega_b - body.omega_b).max() > 0.5


def test_to_stream_carries_the_truth() -> None:
    m = motion("constant", duration_s=1.0)
    s = to_stream(m, source="demo")
    assert s.format == "sim"
    assert s.source == "demo"
    assert s.reference is not None
    assert s.reference.source == "demo"
    np.testing.assert_array_equal(s.reference.quat_wxyz, m.quat_wxyz)
    np.testing.assert_array_equal(s.t_ns, m.t_ns)


@pytest.mark.parametrize("increments", [False, True])
def test_csv_log_reads_back_bit_for_bit_by_numpy(tmp_path: Path, increments: bool) -> None:
    # Awkward floats: signed zeros, subnormals, exponents either way, the extreme int64 stamp.
    rng = np.random.default_rng(11)
    n = 40_000
    t_ns = np.iinfo(np.int64).max - 5_000_000 * np.arange(n, dtype=np.int64)[::-1]
    values = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-30, 30, (n, 3))
    values[:7, 0] = [0.0, -0.0, 5e-324, -1e-310, 1.7976931348623157e300, 1e-5, 123456789.0]
    quat = so3.quat_normalize(rng.normal(size=(n, 4)))
    reference = OrientationSeries(t_ns, quat, "truth")
    if increments:
        stream = GyroStream(t_ns, mean_rates(t_ns, values), "x", "sim", reference=reference, dtheta_b=values)
    else:
        stream = GyroStream(t_ns, values, "x", "sim", reference=reference)
    path = write_log(tmp_path / "log.csv", stream)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:4] == ["t_ns", *(["dtheta_x_rad", "dtheta_y_rad", "dtheta_z_rad"] if increments else
                                    ["wx_rad_s", "wy_rad_s", "wz_rad_s"])]  # fmt: skip
    assert header[4:] == ["qw", "qx", "qy", "qz"]
    back = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64)
    stamps = np.loadtxt(path, delimiter=",", skiprows=1, usecols=0, dtype=np.int64)
    np.testing.assert_array_equal(stamps, t_ns)
    assert back[:, 1:4].tobytes() == values.tobytes()  # -0.0 kept: bytes, not values, compared
    assert back[:, 4:].tobytes() == quat.tobytes()


@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("spiral", {}),
        ("constant", {"speed": 1}),
        ("constant", {"jitter": 1.5}),
        ("constant", {"frame": "up"}),
        ("constant", {"axis": (0, 0, 0)}),
        ("constant", {"bias_rad_s": (1, 2)}),
    ],
)
def test_bad_parameters_are_config_errors(name: str, params: dict[str, Any]) -> None:
    with pytest.raises(ConfigError):
        motion(name, duration_s=1.0, **params)


# --- the ease-in after a still start ---------------------------------------------


def test_ramp_default_and_the_warp_closed_form() -> None:
    m = motion("coning", duration_s=4.0, still_s=1.0)
    assert m.params["ramp_s"] == DEFAULT_RAMP_S
    assert motion("coning", duration_s=1.0).params["ramp_s"] == 0.0
    # s(τ) is the integral of ṡ(τ), ṡ is C³ at both ends of the ramp, and s(R) = R.
    ramp = 0.8
    tau = np.linspace(0.0, 2.0 * ramp, 16001)
    s, sdot = time_warp(tau, ramp)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (sdot[1:] + sdot[:-1]) * np.diff(tau))])
    np.testing.assert_allclose(s, trapezoid, atol=1e-7)
    assert s[8000] == pytest.approx(ramp, abs=1e-15)
    np.testing.assert_array_equal(s[tau >= ramp], tau[tau >= ramp])
    h = 1e-3
    for edge, value in ((0.0, 0.0), (ramp, 1.0)):
        # One-sided differences from the ramp side: value, and three derivatives vanishing to O(h).
        x = edge + (h if edge == 0.0 else -h) * np.arange(5.0)
        v = time_warp(x, ramp)[1]
        assert v[0] == pytest.approx(value, abs=1e-15)
        for order in (1, 2, 3):
            assert abs(np.diff(v, order)[0] / h**order) < 1e5 * h ** (4 - order)
    assert 1.7 < sdot.max() < 1.8
    assert sdot.min() >= 0.0


def test_ramp_rates_are_the_derivative_of_the_truth_and_the_motion_keeps_its_clock() -> None:
    still, ramp = 1.0, 0.5
    m = motion("euler-sine", rate_hz=20_000.0, duration_s=3.0, still_s=still)
    fd = _midpoint_rates(m.t_ns, m.quat_wxyz)
    mean = 0.5 * (m.omega_b[:-1] + m.omega_b[1:])
    assert np.abs(fd - mean).max() < 1e-5 * np.abs(m.omega_b).max() ** 2
    # ω is continuous: no step where the motion starts (changes per 50 µs below 100 rad/s² · 50 µs), as a
    # step there would be.
    assert np.abs(np.diff(m.omega_b, axis=0)).max() < 5e-3
    step = motion("euler-sine", rate_hz=20_000.0, duration_s=3.0, still_s=still, ramp_s=0.0)
    assert np.abs(np.diff(step.omega_b, axis=0)).max() > 1.0
    # After the ramp the motion is the one without a still start, on the same clock.
    plain = motion("euler-sine", rate_hz=20_000.0, duration_s=3.0 - still)
    after = (m.t_ns - m.t_ns[0]) >= (still + ramp) * 1e9
    shift = int(still * 20_000)
    same = np.flatnonzero(after) - shift
    np.testing.assert_allclose(m.omega_b[after], plain.omega_b[same], atol=1e-12)
    assert so3.geodesic_angle(m.quat_wxyz[after], plain.quat_wxyz[same]).max() < 1e-12


def test_ramp_zero_is_the_step_and_bad_ramps_are_config_errors() -> None:
    step = motion("constant", duration_s=3.0, still_s=1.0, ramp_s=0.0)
    k = int(np.argmax((step.t_ns - step.t_ns[0]) >= 1_000_000_000))
    np.testing.assert_allclose(step.omega_b[k], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(step.omega_b[k - 1], 0.0)
    for bad in (-0.1, float("nan"), "soon"):
        with pytest.raises(ConfigError, match="ramp_s"):
            motion("constant", duration_s=2.0, still_s=1.0, ramp_s=bad)


def test_gimbal_pass_inside_the_ramp_is_where_t_cross_says() -> None:
    m = motion("gimbal-pass", rate_hz=1000.0, duration_s=4.0, still_s=0.5, ramp_s=3.0, cross_s=2.0)
    pitch = np.degrees(so3.quat_to_euler_zyx(m.quat_wxyz)[:, 1])
    i = int(np.argmax(pitch))
    assert pitch[i] > 89.9
    assert abs(int(m.t_ns[i]) - m.params["t_cross_ns"]) <= 1_000_000
    assert m.params["t_cross_ns"] > 2_500_000_000  # the ramp starts slowly: the crossing comes later


@pytest.mark.parametrize("name", ["coning", "euler-sine"])
def test_cubic_keeps_its_fourth_order_across_a_still_start(name: str) -> None:
    def error(rate_hz: float, **kw: object) -> float:
        m = motion(name, rate_hz=rate_hz, duration_s=4.0, still_s=1.0, **kw)
        traj = integrate(to_stream(m), omega="cubic", initial=m.quat_wxyz[0])
        return float(so3.geodesic_angle(traj.quat_wxyz, m.quat_wxyz).max())

    errors = np.array([error(r) for r in (100.0, 200.0, 400.0)])
    np.testing.assert_allclose(np.log2(errors[:-1] / errors[1:]), 4.0, atol=0.4)
    # A step in ω where the motion starts makes every ω model first order there.
    steps = np.array([error(r, ramp_s=0.0) for r in (100.0, 200.0)])
    np.testing.assert_allclose(np.log2(steps[0] / steps[1]), 1.0, atol=0.2)
    assert steps[1] > 1000 * errors[1]


def test_static_bias_over_a_still_start_recovers_the_injected_bias() -> None:
    bias = np.array([0.012, -0.021, 0.0304])
    m = motion("euler-sine", duration_s=8.0, still_s=2.0, bias_rad_s=bias)
    info = static_bias(to_stream(m))
    np.testing.assert_allclose(info.rad_s, bias, atol=1e-6)
    ((_, t1),) = info.still_intervals_ns
    assert t1 < m.t_ns[0] + 2_000_000_000  # only samples at rest
    # The default run corrected by it follows the truth across the start of the motion; across a step
    # in ω it would be a tenth of a degree off from there on.
    traj = integrate(to_stream(m), bias=info.rad_s, initial=m.quat_wxyz[0])
    assert np.degrees(so3.geodesic_angle(traj.quat_wxyz, m.quat_wxyz).max()) < 1e-4
    step = motion("euler-sine", duration_s=8.0, still_s=2.0, bias_rad_s=bias, ramp_s=0.0)
    np.testing.assert_allclose(static_bias(to_stream(step)).rad_s, bias, atol=1e-6)
    traj = integrate(to_stream(step), bias=info.rad_s, initial=step.quat_wxyz[0])
    assert np.degrees(so3.geodesic_angle(traj.quat_wxyz, step.quat_wxyz)[-1]) > 0.1


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("constant", {"seed": "abc"}, "seed: expected a number"),
        ("constant", {"rate_rad_s": "abc"}, "rate_rad_s: expected a number"),
        ("constant", {"jitter": "abc"}, "jitter: expected a number"),
        ("coning", {"half_angle_deg": "abc"}, "half_angle_deg: expected a number"),
        ("constant", {"still_s": "abc"}, "still_s: expected a number"),
        ("constant", {"t0_ns": 1.5e30}, "t0_ns"),
        ("constant", {"seed": 1.5}, "whole number"),
        ("constant", {"noise_rad_s": -1.0}, "noise_rad_s >= 0"),
        ("constant", {"axis": [1.0, 2.0]}, "three"),
        ("constant", {"frame": 3.0}, "expected text"),
    ],
)
def test_bad_parameter_values_name_the_parameter(name: str, params: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        motion(name, rate_hz=100.0, duration_s=1.0, **params)


def test_absurd_length_is_refused_before_allocating() -> None:
    with pytest.raises(ConfigError, match="samples"):
        motion("constant", rate_hz=1e12, duration_s=10.0)
